"""The quasi-static (slow) model of the elastic-joint robot: the thesis's (4.28).

The thesis (section 4.3, experimental setup) states that the singular perturbation approach
turns the elastic system (4.26) under the joint torque controller (4.27) into "a rigid-body
model with the mass matrix D~_s", but the equation (4.28) itself is missing from the text
(it refers to [51], Ott et al.). Derivation, per joint i = 1..7 (all matrices diagonal):

1. Elastic joints (4.26): ``D_s qdd + C_s qd + g_s = [tau_J; 0; 0] + tau_ext`` (4.26a) and
   ``B thetadd + tau_J = tau_m`` (4.26b), with the joint (spring) torque
   ``tau_J = K (theta - q)``.
2. Joint torque controller (4.27): ``tau_m = tau_d - K_tau (tau_J - tau_d) - eps D_tau
   (thetad - qd)``. Inserted in (4.26b) and divided by ``I + K_tau``:

       B~ thetadd + tau_J = tau_d - eps D~_tau (thetad - qd),
       B~ = (I + K_tau)^-1 B,  D~_tau = (I + K_tau)^-1 D_tau.

3. Take tau_J as the fast variable: theta = q + K^-1 tau_J, so thetadd = qdd + K^-1 tau_Jdd and

       B~ K^-1 tau_Jdd + eps D~_tau K^-1 tau_Jd + tau_J = tau_d - B~ qdd.

   With the stiffness written K = K_0 / eps^2 (eps^2 = 1 / stiffness scale), the left side
   is ``eps^2 B~ K_0^-1 tau_Jdd + eps^3 ... + tau_J``: a fast second-order system with time
   constant eps sqrt(B~ / K_0) = sqrt(B~ / K) around its equilibrium. Setting eps = 0 (Tikhonov)
   leaves the quasi-static manifold

       tau_J = tau_d - B~ qdd.

4. Inserted in (4.26a), the slow model (4.28):

       (D_s(q) + diag(B~, 0, 0)) qdd + C_s(q, qd) qd + g_s(q) = [tau_d; 0; 0] + tau_ext,s

   i.e. the rigid-body model (2.42) with the mass matrix D~_s = D_s + diag(B~, 0_2) and the
   desired joint torque tau_d as input; D_tau drops out (it only damps the fast part) and the
   spring stiffness K no longer appears. Without the torque loop (K_tau = D_tau = 0)
   tau_d = tau_m and B~ = B: the links feel the full reflected rotor inertia.

The thesis's controller uses B~ = I "empirically" (section 4.3); this plant takes B~ from the
plant parameters B and K_tau so that it is the limit of the elastic plant
(SphericalPendulumRobotElastic) for K -> infinity. By step 3 the difference of the two
solutions shrinks as 1/K when the joint modes are undamped (the spring deflection that
deviates from the manifold is O(B~ qdd / K)), and as 1/sqrt(K) when the torque loop damps
them with a fixed damping ratio (D_tau ~ sqrt(K B): the damping term lags tau_J behind the
manifold by O(sqrt(B~ / K)) times its rate); tests/plants/test_quasi_static_plant.py measures
orders 0.97-0.99 and 0.50. The fastest
remaining modes are the rigid ones, so the model is not stiff: 1 ms fixed steps suffice.
Friction acts on the link side, as in the elastic plant.
"""

from __future__ import annotations

import casadi as ca

from . import dynamics as dyn
from . import system
from .parameters import Params

N_Q, N_TAU = system.N_Q, system.N_TAU


def reflected_rotor_inertia(P: Params, K_tau) -> list:
    """B~ = B / (1 + K_tau) of joints 1..7 (step 2 above)."""
    return system.torque_controlled_motor_inertia(P, K_tau)


def modified_mass_matrix(q: ca.SX, P: Params, K_tau) -> ca.SX:
    """D~_s(q) = D_s(q) + diag(B~, 0, 0) of (4.28)."""
    Bt = reflected_rotor_inertia(P, K_tau)
    return system.mass_matrix(q, P) + ca.diag(ca.vertcat(*Bt, 0, 0))


def quasi_static_acceleration(q: ca.SX, qd: ca.SX, tau_d, F_ext, P: Params, K_tau,
                              friction: bool = True) -> ca.SX:
    """qdd of (4.28): D~_s^-1 ([tau_d; 0; 0] + tau_ext + tau_f - C_s qd - g_s)."""
    js = system.joints(q, P)
    Bt = reflected_rotor_inertia(P, K_tau)
    M = dyn.composite_mass_matrix(js) + ca.diag(ca.vertcat(*Bt, 0, 0))
    rhs = system.input_map(tau_d) - system.bias_forces(q, qd, F_ext, P)
    if friction:
        rhs = rhs + system.friction_torque(qd, P)
    return dyn.cholesky_solve(M, rhs)


def quasi_static_state_derivative(x: ca.SX, tau_d, F_ext, P: Params, K_tau,
                                  friction: bool = True) -> ca.SX:
    """Slow model (4.28) for x = [q (9); qd (9)]."""
    q, qd = x[:N_Q], x[N_Q:]
    return ca.vertcat(qd, quasi_static_acceleration(q, qd, tau_d, F_ext, P, K_tau, friction))


def quasi_static_joint_torque(x: ca.SX, tau_d, F_ext, P: Params, K_tau,
                              friction: bool = True) -> ca.SX:
    """The spring torques tau_J = tau_d - B~ qdd on the slow manifold (step 3 above): what
    K (theta - q) of the elastic plant tends to as K grows."""
    qdd = quasi_static_acceleration(x[:N_Q], x[N_Q:], tau_d, F_ext, P, K_tau, friction)
    Bt = reflected_rotor_inertia(P, K_tau)
    return ca.vertcat(*[tau_d[i] - Bt[i] * qdd[i] for i in range(N_TAU)])
