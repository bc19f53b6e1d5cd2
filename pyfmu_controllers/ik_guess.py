"""Step 2 of the swing-up pipeline: inverse kinematics and dynamics conversion (section 3.2).

The Cartesian solution of step 1 (r, rd, rdd on the grid) becomes a trajectory of the complete
system that serves as the initial guess of step 3:

- tool twist and its derivative with zero angular part (3.17);
- joint velocities and accelerations by the pseudo-inverse of the tool Jacobian (3.18),
  qd_r = J^+ zd, qdd_r = J^+ (zdd - Jdot qd_r);
- joint angles by the explicit Euler method (3.19) from q_r^0 (3.22);
- pendulum angles and velocities taken over from step 1, their accelerations from f_p (3.20);
- torques from the equations of motion (2.42) without disturbance, tau = first 7 entries of
  D qdd + C qd + g (3.21), evaluated with the recursive Newton-Euler inverse dynamics.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from sip_physics import kinematics, system
from sip_physics.parameters import ParameterSet

from .ocp_cartesian import CartesianSolution, pendulum_rhs


@dataclass
class JointTrajectory:
    """A trajectory of the complete system on the grid ``t``: q, qd, qdd (9 x N), tau (7 x N)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray

    @property
    def n(self) -> int:
        return self.t.size


def limit_ratios(traj: JointTrajectory, pset: ParameterSet) -> dict[str, np.ndarray]:
    """max_i |value| / limit for joints 1..7 (Table A.1): keys ``q``, ``qd``, ``tau``."""
    return {
        "q": np.abs(traj.q[:7]).max(axis=1) / pset.q_limit,
        "qd": np.abs(traj.qd[:7]).max(axis=1) / pset.qd_limit,
        "tau": np.abs(traj.tau).max(axis=1) / pset.tau_limit,
    }


def limit_reserve(traj: JointTrajectory, pset: ParameterSet) -> float:
    """Smallest reserve 1 - |value| / limit over q, qd, tau of all 7 axes (the thesis: 24 %)."""
    return float(1.0 - max(r.max() for r in limit_ratios(traj, pset).values()))


def _kinematics_functions(pset: ParameterSet) -> tuple[ca.Function, ca.Function]:
    q = ca.SX.sym("q", 7)
    qd = ca.SX.sym("qd", 7)
    d = pset.params.d
    J = ca.Function("J", [q], [kinematics.tool_jacobian(q, d)], {"cse": True})
    Jdot = ca.Function("Jdot", [q, qd], [kinematics.tool_jacobian_dot(q, qd, d)], {"cse": True})
    return J, Jdot


def inverse_dynamics_function(pset: ParameterSet) -> ca.Function:
    """``tau_full(q, qd, qdd)``: D qdd + C qd + g of the complete system (9 entries)."""
    q, qd, qdd = (ca.SX.sym(n, 9) for n in ("q", "qd", "qdd"))
    return ca.Function("inverse_dynamics", [q, qd, qdd],
                       [system.inverse_dynamics(q, qd, qdd, None, pset.params)], {"cse": True})


def convert(cart: CartesianSolution, pset: ParameterSet) -> JointTrajectory:
    """Equations (3.17)-(3.21): the step-1 solution as a joint trajectory from q_r^0."""
    t, x, u = cart.t, cart.x, cart.u
    n = t.size
    J, Jdot = _kinematics_functions(pset)
    qr = np.zeros((7, n))
    qdr = np.zeros((7, n))
    qddr = np.zeros((7, n))
    qr[:, 0] = pset.q0[:7]
    for i in range(n):
        zd = np.r_[x[7:10, i], np.zeros(3)]  # (3.17)
        zdd = np.r_[u[:, i], np.zeros(3)]
        Ji = np.array(J(qr[:, i]))
        Jp = np.linalg.pinv(Ji)
        qdr[:, i] = Jp @ zd  # (3.18)
        qddr[:, i] = Jp @ (zdd - np.array(Jdot(qr[:, i], qdr[:, i])) @ qdr[:, i])
        if i + 1 < n:
            qr[:, i + 1] = qr[:, i] + (t[i + 1] - t[i]) * qdr[:, i]  # (3.19)
    fp = np.array(pendulum_rhs(pset).map(n)(x, u))
    q = np.vstack([qr, x[0:2]])  # (3.20)
    qd = np.vstack([qdr, x[2:4]])
    qdd = np.vstack([qddr, fp[2:4]])
    tau_full = np.array(inverse_dynamics_function(pset).map(n)(q, qd, qdd))  # (3.21a)
    return JointTrajectory(t=t.copy(), q=q, qd=qd, qdd=qdd, tau=tau_full[:7])  # (3.21b)
