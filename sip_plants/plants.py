"""The plant FMUs as continuous :class:`~fmu_build.contract.Component` definitions (DESIGN.md 3-4).

- ``SphericalPendulumRobot``: rigid 9-DOF system (2.43), 18 states;
- ``SphericalPendulumRobotElastic``: elastic joints (4.26), 32 states, ``tau`` = motor torque, or the
  desired joint torque when the optional joint torque controller (4.27) is on;
- ``SphericalPendulumRobotQuasiStatic``: the quasi-static (slow) model (4.28) of the elastic plant
  under the joint torque controller, the singular-perturbation limit K -> infinity: rigid form,
  mass matrix D_s + diag(B~, 0, 0), 18 states, not stiff;
- ``SphericalPendulumCartesian``: pendulum with Cartesian acceleration input (2.25), 10 states.

Every physical parameter is an FMU parameter (names of :func:`parameter_layout`); initial
states come from parameters ``q0[i]``, ``qd0[i]`` (defaults: robot at (3.22), pendulum hanging).
A definition keeps only the parameters its equations use.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from fmu_build.contract import CONTINUOUS, Component, Signals, Var, select_parameters, vector_vars
from sip_physics import dynamics_derivatives, pendulum, singular_perturbation, system
from sip_physics import kinematics as kin
from sip_physics.parameters import ParameterSet, load_parameter_set, validity_conditions

RAD, RAD_S, NM = "rad", "rad/s", "N.m"
# Default RK4 steps of Co-Simulation. Rigid: one RK4 step per 1 ms communication step; the
# closed-loop 2 s comparison with CVODE at 1e-12 stays at 2.3e-9 rad (1.5e-9 with 0.5 ms),
# far inside 1e-6 (tests/plants). Elastic: the joint springs resonate up to about 160 Hz with
# the assumed K and B (sqrt(K / B_link)), so 0.1 ms.
H_INT_RIGID = 1e-3
H_INT_ELASTIC = 1e-4

F_EXT = [Var("F_ext[1]", "N", "disturbance force at the rod end along x0 (2.18)", 0.0),
         Var("F_ext[2]", "N", "disturbance force at the rod end along y0 (2.18)", 0.0)]
TOOL_POSITION = [Var(f"r[{k}]", "m", f"tool attachment point, {'xyz'[k-1]} in frame 0") for k in range(1, 4)]


# Joints 8 and 9 are the pendulum's two angles (Table 2.1): joint 8 turns about the tool axis
# z_t, joint 9 about the axis z_8 of frame 8; both 0 is the rod upright (2.23).
PENDULUM_JOINT = {8: "pendulum angle 1, about the tool axis z_t", 9: "pendulum angle 2, about the axis z_8"}


def _vars(prefix, idx, unit, what, start=None):
    return vector_vars(prefix, idx, unit, what, start)


def _joint_vars(prefix, idx, unit, what, start=None):
    """Joint quantities; joints 8 and 9 are named as the pendulum angles."""
    return vector_vars(prefix, idx, unit, what, start, labels=PENDULUM_JOINT)


def _parameters(pset: ParameterSet):
    """The physical parameters (every one of :func:`parameter_layout`; :func:`_finish` keeps
    the ones the FMU exposes) as a :class:`Signals` column, and the :class:`Params` view."""
    p = Signals("parameter")
    P = p.add_model_parameters(pset, description_prefix="")
    return p, P


def _add(p: Signals, sym: ca.SX, variables: list[Var]) -> ca.SX:
    """Declare the parameters ``variables`` for the entries of the column symbol ``sym``."""
    for k, v in enumerate(variables):
        p.add(sym[k], v)
    return sym


def _initial_joint_state(p: Signals, pset: ParameterSet):
    """The parameters q0[1..9], qd0[1..9] (the initial state)."""
    q0 = _add(p, ca.SX.sym("q0", 9), _joint_vars("q0", range(1, 10), RAD, "initial angle of joint", pset.q0))
    qd0 = _add(p, ca.SX.sym("qd0", 9), _joint_vars("qd0", range(1, 10), RAD_S, "initial velocity of joint", pset.qd0))
    return q0, qd0


def _finish(name, description, x, u, p: Signals, P, xdot, y, x0, states, inputs, outputs,
            keep_name, h_int) -> Component:
    """Keep the physical parameters ``keep_name`` selects (the equations must use no other),
    add the physics' validity checks on them, build the component."""
    try:
        p_sym, p_vars, checks = select_parameters(p, [xdot, y, x0], model_checks=validity_conditions(P),
                                                  keep=keep_name)
    except ValueError as e:
        raise ValueError(f"{name}: {e}") from None
    return Component(
        name=name, description=description, kind=CONTINUOUS, x=x, u=u, p=p_sym,
        xdot=xdot, y=y, x0=x0, states=states, inputs=inputs, outputs=outputs,
        parameters=p_vars, state_is_output=[True] * x.numel(), checks=checks, h_int=h_int)


def _not_elastic(name: str) -> bool:
    return not name.startswith(("K[", "B["))


def _pendulum_only(name: str) -> bool:
    return name in ("g", "d[4]", "d[5]", "fc_eps") or any(
        name.startswith(f"{k}[{i}") for k in ("m", "com", "I", "fv", "fc") for i in (8, 9))


def rigid_plant(pset: ParameterSet | None = None) -> Component:
    """The rigid 9-DOF system (2.43) with friction (default off)."""
    pset = pset or load_parameter_set()
    p, P = _parameters(pset)
    x = ca.SX.sym("x", 18)
    u = ca.SX.sym("u", 9)
    tau, F = u[:7], u[7:]
    xdot = system.state_derivative(x, tau, F, P)
    y = kin.robot_frames(x[:7], P.d)[-1][:3, 3]
    q0, qd0 = _initial_joint_state(p, pset)
    states = _joint_vars("q", range(1, 10), RAD, "angle of joint") + _joint_vars("qd", range(1, 10), RAD_S, "velocity of joint")
    inputs = _vars("tau", range(1, 8), NM, "torque of joint", np.zeros(7)) + F_EXT
    defn = _finish("SphericalPendulumRobot",
                   "KUKA LWR IV+ with spherical inverted pendulum, rigid joints (thesis eq. 2.43)",
                   x, u, p, P, xdot, y, ca.vertcat(q0, qd0), states, inputs, TOOL_POSITION, _not_elastic,
                   H_INT_RIGID)
    z = ca.vertcat(x, u)
    J_qdd = dynamics_derivatives.acceleration_jacobian(x[:9], x[9:], system.input_map(tau), F, P, z)
    defn.jacobian = dynamics_derivatives.state_jacobian(
        xdot, y, z, slice(9, 18), J_qdd, dynamics_derivatives.tool_position_jacobian(x[:9], P, z))
    return defn


def elastic_plant(pset: ParameterSet | None = None) -> Component:
    """The elastic-joint system (4.26) with the optional joint torque controller (4.27);
    motors start at the angles that hold q0 at rest.

    Parameters ``K_tau[1..7]`` (dimensionless) and ``D_tau[1..7]`` (N.m.s/rad, epsilon folded
    in) are the gains of the robot's own joint torque loop (4.27),
    ``tau_m = tau - K_tau (K (theta - q) - tau) - D_tau (thetad - qd)``. They default to 0:
    then ``tau`` is the motor torque exactly as without the loop. With the loop on, ``tau`` is
    the desired joint torque tau_d and the links feel the motor inertia B~ = B / (1 + K_tau)
    (the B~ of (4.28) a controller should use). The thesis gives no values (the KUKA controller
    is a black box, 6.1.2); see cosim/scenarios/thesis-experiment-gains.toml for the assumed ones.
    The loop makes the joint modes faster (at the upright posture: 200-1700 rad/s without it,
    630-1750 rad/s with K_tau = 10 and D_tau for a damping ratio 0.7, about 2000 rad/s with
    K_tau = 50), so the default RK4 step h_int = 1e-4 s stays stable and accurate
    (|lambda h| <= 0.2) up to K_tau of about 50; scale h_int down beyond that.
    """
    pset = pset or load_parameter_set()
    p, P = _parameters(pset)
    x = ca.SX.sym("x", 32)
    u = ca.SX.sym("u", 9)
    q0, qd0 = _initial_joint_state(p, pset)
    K_tau = _add(p, ca.SX.sym("K_tau", 7), [
        Var(f"K_tau[{j}]", "1", f"joint torque controller (4.27): torque feedback gain K_tau of joint {j} "
            "(0 with D_tau = 0: tau is the motor torque)", 0.0, min=0.0) for j in range(1, 8)])
    D_tau = _add(p, ca.SX.sym("D_tau", 7), [
        Var(f"D_tau[{j}]", "N.m.s/rad", f"joint torque controller (4.27): damping epsilon D_tau of "
            f"joint {j} on thetad - qd", 0.0, min=0.0) for j in range(1, 8)])
    xdot = system.elastic_state_derivative(x, u[:7], u[7:], P, K_tau=ca.vertsplit(K_tau), D_tau=ca.vertsplit(D_tau))
    y = kin.robot_frames(x[:7], P.d)[-1][:3, 3]
    x0 = ca.vertcat(q0, qd0, system.elastic_rest_motor_angles(q0, P), qd0[:7])
    states = (_joint_vars("q", range(1, 10), RAD, "link angle of joint") + _joint_vars("qd", range(1, 10), RAD_S, "link velocity of joint")
              + _vars("theta", range(1, 8), RAD, "motor angle (over gear ratio) of joint")
              + _vars("thetad", range(1, 8), RAD_S, "motor velocity (over gear ratio) of joint"))
    inputs = (_vars("tau", range(1, 8), NM, "motor torque times gear ratio (K_tau = D_tau = 0) or desired joint "
                    "torque tau_d of the joint torque controller 4.27 (else) of joint", np.zeros(7)) + F_EXT)
    defn = _finish("SphericalPendulumRobotElastic",
                   "KUKA LWR IV+ with spherical inverted pendulum, elastic joints (thesis eq. 4.26) "
                   "and optional joint torque controller (4.27)",
                   x, u, p, P, xdot, y, x0, states, inputs, TOOL_POSITION, lambda name: True, H_INT_ELASTIC)
    z = ca.vertcat(x, u)
    J_qdd = dynamics_derivatives.acceleration_jacobian(x[:9], x[9:18], system.input_map(system.spring_torque(x, P)),
                                                       u[7:], P, z)
    defn.jacobian = dynamics_derivatives.state_jacobian(
        xdot, y, z, slice(9, 18), J_qdd, dynamics_derivatives.tool_position_jacobian(x[:9], P, z))
    return defn


def _no_stiffness(name: str) -> bool:
    return not name.startswith("K[")


def quasi_static_plant(pset: ParameterSet | None = None) -> Component:
    """The quasi-static model (4.28) of the elastic plant (derivation in
    :mod:`sip_physics.singular_perturbation`): ``tau`` is the desired joint torque tau_d of
    the joint torque controller (4.27) (the motor torque when ``K_tau = 0``), the links feel
    the rotor inertia B~ = B / (1 + K_tau); parameters as the elastic plant without K and D_tau.
    """
    pset = pset or load_parameter_set()
    p, P = _parameters(pset)
    x = ca.SX.sym("x", 18)
    u = ca.SX.sym("u", 9)
    tau, F = u[:7], u[7:]
    q0, qd0 = _initial_joint_state(p, pset)
    K_tau = _add(p, ca.SX.sym("K_tau", 7), [
        Var(f"K_tau[{j}]", "1", f"joint torque controller (4.27): torque feedback gain K_tau of joint {j}; "
            "the links feel the rotor inertia B / (1 + K_tau) (0: tau is the motor torque)", 0.0, min=0.0)
        for j in range(1, 8)])
    K_tau_list = ca.vertsplit(K_tau)
    xdot = singular_perturbation.quasi_static_state_derivative(x, tau, F, P, K_tau_list)
    y = kin.robot_frames(x[:7], P.d)[-1][:3, 3]
    states = _joint_vars("q", range(1, 10), RAD, "angle of joint") + _joint_vars("qd", range(1, 10), RAD_S, "velocity of joint")
    inputs = _vars("tau", range(1, 8), NM, "desired joint torque tau_d of the joint torque controller 4.27 "
                   "(the motor torque times gear ratio when K_tau = 0) of joint", np.zeros(7)) + F_EXT
    defn = _finish("SphericalPendulumRobotQuasiStatic",
                   "KUKA LWR IV+ with spherical inverted pendulum, quasi-static model of the elastic joints "
                   "under the joint torque controller (singular perturbation, thesis eqs. 4.26-4.28): "
                   "rigid-body form with the mass matrix D_s + diag(B / (1 + K_tau), 0, 0)",
                   x, u, p, P, xdot, y, ca.vertcat(q0, qd0), states, inputs, TOOL_POSITION, _no_stiffness,
                   H_INT_RIGID)
    z = ca.vertcat(x, u)
    J_qdd = dynamics_derivatives.acceleration_jacobian(
        x[:9], x[9:], system.input_map(tau), F, P, z,
        rotor_inertia=singular_perturbation.reflected_rotor_inertia(P, K_tau_list))
    defn.jacobian = dynamics_derivatives.state_jacobian(
        xdot, y, z, slice(9, 18), J_qdd, dynamics_derivatives.tool_position_jacobian(x[:9], P, z))
    return defn


def cartesian_plant(pset: ParameterSet | None = None) -> Component:
    """The pendulum with Cartesian acceleration input (2.25); starts hanging at r0 = r(q0)."""
    pset = pset or load_parameter_set()
    p, P = _parameters(pset)
    x = ca.SX.sym("x", 10)
    u = ca.SX.sym("u", 5)
    xdot = pendulum.state_derivative(x, u[:3], u[3:], P)
    r0_default = np.array(ca.evalf(kin.robot_frames(pset.q0[:7], pset.params.d)[-1][:3, 3])).ravel()
    init = _add(p, ca.SX.sym("init", 10), _joint_vars("q0", (8, 9), RAD, "initial angle of joint", pset.q0[7:])
               + _joint_vars("qd0", (8, 9), RAD_S, "initial velocity of joint", pset.qd0[7:])
               + [Var(f"r0[{k}]", "m", f"initial tool position {'xyz'[k-1]} (default: r at (3.22))", float(r0_default[k-1])) for k in range(1, 4)]
               + [Var(f"rd0[{k}]", "m/s", f"initial tool velocity {'xyz'[k-1]}", 0.0) for k in range(1, 4)])
    states = (_joint_vars("q", (8, 9), RAD, "angle of joint") + _joint_vars("qd", (8, 9), RAD_S, "velocity of joint")
              + TOOL_POSITION
              + [Var(f"rd[{k}]", "m/s", f"tool velocity, {'xyz'[k-1]} in frame 0") for k in range(1, 4)])
    inputs = [Var(f"rdd[{k}]", "m/s2", f"tool acceleration, {'xyz'[k-1]} in frame 0 (2.2)", 0.0) for k in range(1, 4)] + F_EXT
    return _finish("SphericalPendulumCartesian",
                   "Spherical inverted pendulum with Cartesian acceleration input (thesis eq. 2.25)",
                   x, u, p, P, xdot, ca.SX(0, 1), init, states, inputs, [], _pendulum_only, H_INT_RIGID)


PLANTS = {"SphericalPendulumRobot": rigid_plant, "SphericalPendulumRobotElastic": elastic_plant,
          "SphericalPendulumRobotQuasiStatic": quasi_static_plant,
          "SphericalPendulumCartesian": cartesian_plant}
