"""The complete 9-DOF system (section 2.4), its elastic-joint extension (4.26) with the
optional joint torque controller (4.27), and friction.

State ``x_s = [q_s; qd_s]`` (18), input ``u_s = tau`` (7, eq. 2.32), disturbance
``F_ext = [F_x, F_y]`` at the rod end (2.18). Functions take a :class:`Params` whose entries
are floats or SX, so they serve numerics and FMU code generation alike.
"""

from __future__ import annotations

import casadi as ca

from . import dynamics as dyn
from . import kinematics as kin
from .parameters import Params

N_Q = 9
N_TAU = 7


def joints(q: ca.SX, P: Params) -> list[dyn.Joint]:
    """Joints 1..9 with their bodies (Table 2.3). Joint i turns about z_{i-1}; joint 8 about
    z_t (the tool frame is fixed to body 7)."""
    frames = kin.system_frames(q, P.d)
    # frames: 0..6 -> DH frames 1..7, 7 -> t, 8 -> frame 8, 9 -> frame 9
    body_frames = frames[:7] + frames[8:10]
    parents = [ca.SX.eye(4)] + frames[:6] + [frames[7], frames[8]]
    out = []
    for i in range(N_Q):
        Tp, Tb = parents[i], body_frames[i]
        out.append(dyn.Joint("R", Tp[:3, 2], Tp[:3, 3], Tb[:3, :3], Tb[:3, 3],
                             P.m[i], P.com[i], P.inertia_matrix(i)))
    return out


def rod_end_position(q, P: Params):
    """p_0,s^e: end of the rod in the complete system (2.14, 2.41)."""
    return kin.rod_end(kin.system_frames(q, P.d)[-1], P.d)


def external_force(F_ext) -> ca.SX:
    """F_ext of eq. (2.18): [F_x, F_y, 0]."""
    return ca.vertcat(F_ext[0], F_ext[1], 0)


def mass_matrix(q: ca.SX, P: Params) -> ca.SX:
    """D_s(q_s), eq. (2.35)."""
    return dyn.mass_matrix(joints(q, P), q)


def coriolis_matrix(q: ca.SX, qd: ca.SX, P: Params) -> ca.SX:
    """C_s(q_s, qd_s), eq. (2.36)."""
    return dyn.coriolis_matrix(mass_matrix(q, P), q, qd)


def gravity_vector(q: ca.SX, P: Params) -> ca.SX:
    """g_s(q_s), eqs. (2.37)-(2.38)."""
    return dyn.gravity_vector(joints(q, P), q, P.g)


def input_map(tau) -> ca.SX:
    """tau_s of eq. (2.40): the 7 motor torques act on joints 1..7, none on 8 and 9."""
    return ca.vertcat(tau, 0, 0)


def external_torque(q: ca.SX, F_ext, P: Params) -> ca.SX:
    """tau_ext,s = (J_0v,s^e)^T F_ext, eq. (2.41)."""
    return ca.jacobian(rod_end_position(q, P), q).T @ external_force(F_ext)


def friction_torque(qd, P: Params) -> ca.SX:
    """Viscous plus tanh-smoothed Coulomb friction on joints 1..9 (zero by default)."""
    return ca.vertcat(*[-P.fv[i] * qd[i] - P.fc[i] * ca.tanh(qd[i] / P.fc_eps) for i in range(N_Q)])


def bias_forces(q, qd, F_ext, P: Params) -> ca.SX:
    """C_s qd + g_s - tau_ext,s by recursive Newton-Euler (equal to 2.36-2.41 combined)."""
    q_ = ca.vertcat(*[q[i] for i in range(N_Q)])
    js = joints(q_, P)
    fe = (external_force(F_ext), rod_end_position(q_, P)) if F_ext is not None else None
    return dyn.rnea(js, qd, ca.SX.zeros(N_Q), P.g, fe)


def inverse_dynamics(q, qd, qdd, F_ext, P: Params) -> ca.SX:
    """Left side of (2.42) minus tau_ext: D qdd + C qd + g - J_e^T F_ext (RNEA)."""
    js = joints(q, P)
    fe = (external_force(F_ext), rod_end_position(q, P)) if F_ext is not None else None
    return dyn.rnea(js, qd, qdd, P.g, fe)


def forward_dynamics(q: ca.SX, qd: ca.SX, tau, F_ext, P: Params, friction: bool = True) -> ca.SX:
    """Joint accelerations of (2.43): D^-1 (tau_s + tau_ext + tau_f - C qd - g)."""
    rhs = input_map(tau) - bias_forces(q, qd, F_ext, P)
    if friction:
        rhs = rhs + friction_torque(qd, P)
    return dyn.cholesky_solve(dyn.composite_mass_matrix(joints(q, P)), rhs)


def state_derivative(x: ca.SX, tau, F_ext, P: Params, friction: bool = True) -> ca.SX:
    """f_s of eq. (2.43) for x_s = [q_s; qd_s]."""
    q, qd = x[:N_Q], x[N_Q:]
    return ca.vertcat(qd, forward_dynamics(q, qd, tau, F_ext, P, friction))


def energy(q: ca.SX, qd: ca.SX, P: Params) -> ca.SX:
    """Total energy T + V of the rigid system (conserved without input, disturbance, friction)."""
    js = joints(q, P)
    return 0.5 * qd.T @ dyn.mass_matrix(js, q) @ qd + dyn.potential_energy(js, P.g)


def spring_torque(x: ca.SX, P: Params) -> ca.SX:
    """Joint torques K (theta - q) of the springs of joints 1..7 (4.26) for the elastic state x."""
    q, th = x[:N_Q], x[2 * N_Q:2 * N_Q + N_TAU]
    return ca.vertcat(*[P.K[i] * (th[i] - q[i]) for i in range(N_TAU)])


def joint_torque_control(x: ca.SX, tau_d, P: Params, K_tau, D_tau) -> ca.SX:
    """Motor torque of the joint torque controller (4.27), the robot's own inner loop:

        tau_m = tau_d - K_tau (K (theta - q) - tau_d) - D_tau (thetad - qd)

    per joint 1..7, with the singular perturbation parameter epsilon folded into ``D_tau``
    (N.m.s/rad); ``K_tau`` is dimensionless. ``K_tau = D_tau = 0`` gives ``tau_m = tau_d``.

    Closed with (4.26b) this reads ``B/(1+K_tau) thetadd + K (theta - q) = tau_d
    - D_tau/(1+K_tau) (thetad - qd)``: the torque loop scales the motor inertia seen by the
    links down to B~ = B / (1 + K_tau) (:func:`torque_controlled_motor_inertia`), and in the
    quasi-static limit the spring torque equals tau_d, giving the rigid model with
    D~ = D + diag(B~, 0, 0) of (4.28). With the link held, the loop is
    ``B e'' + D_tau e' + (1 + K_tau) K e = (1 + K_tau) tau_d`` (e = theta - q).
    """
    q, qd = x[:N_Q], x[N_Q:2 * N_Q]
    th, thd = x[2 * N_Q:2 * N_Q + N_TAU], x[2 * N_Q + N_TAU:]
    return ca.vertcat(*[tau_d[i] - K_tau[i] * (P.K[i] * (th[i] - q[i]) - tau_d[i]) - D_tau[i] * (thd[i] - qd[i])
                        for i in range(N_TAU)])


def torque_controlled_motor_inertia(P: Params, K_tau) -> list:
    """B~ = B / (1 + K_tau) of joints 1..7: the motor inertia the links feel under (4.27),
    the B~ of the quasi-static model (4.28) consistent with the torque loop."""
    return [P.B[i] / (1 + K_tau[i]) for i in range(N_TAU)]


def elastic_state_derivative(x: ca.SX, tau, F_ext, P: Params, friction: bool = True,
                             K_tau=None, D_tau=None) -> ca.SX:
    """Elastic-joint system (4.26a-b); x = [q (9); qd (9); theta (7); thetad (7)].

    The springs K act between motor angle theta and link angle q of joints 1..7; friction
    acts on the link side as in the rigid model. Without ``K_tau`` and ``D_tau`` (both None),
    ``tau`` is the motor torque tau_m. With either given (7 entries each; a missing one counts
    as zero), ``tau`` is the desired joint torque tau_d of the joint torque controller (4.27)
    (:func:`joint_torque_control`), which computes the motor torque.
    """
    q, qd = x[:N_Q], x[N_Q:2 * N_Q]
    thd = x[2 * N_Q + N_TAU:]
    if K_tau is None and D_tau is None:
        tau_m = tau
    else:
        zero = [0.0] * N_TAU
        tau_m = joint_torque_control(x, tau, P, zero if K_tau is None else K_tau, zero if D_tau is None else D_tau)
    spring = spring_torque(x, P)
    qdd = forward_dynamics(q, qd, spring, F_ext, P, friction)
    thdd = ca.vertcat(*[(tau_m[i] - spring[i]) / P.B[i] for i in range(N_TAU)])
    return ca.vertcat(qd, qdd, thd, thdd)


def elastic_rest_motor_angles(q: ca.SX, P: Params) -> ca.SX:
    """Motor angles that hold the links at rest at q against gravity: theta = q + K^-1 g_r(q).

    This rest state does not depend on the joint torque controller (4.27): at rest the spring
    torque equals tau_m = tau_d = g_r(q) whatever K_tau and D_tau are.
    """
    g = bias_forces(q, ca.SX.zeros(N_Q), None, P)
    return ca.vertcat(*[q[i] + g[i] / P.K[i] for i in range(N_TAU)])


def tool_pose(q, P: Params) -> ca.SX:
    """4x4 pose of the tool attachment point T_0^t for q_r (or q_s)."""
    return kin.robot_frames(q, P.d)[-1]


def linearization(P: Params, friction: bool = False) -> ca.Function:
    """``lin(x, u) -> (A, B)`` of (2.43) along a trajectory, eq. (4.6b-c)."""
    x = ca.SX.sym("x", 2 * N_Q)
    u = ca.SX.sym("u", N_TAU)
    f = state_derivative(x, u, ca.SX.zeros(2), P, friction)
    return ca.Function("linearization", [x, u], [ca.jacobian(f, x), ca.jacobian(f, u)], ["x", "u"], ["A", "B"])
