"""Step 1 of the swing-up pipeline: the pendulum with Cartesian acceleration input (section 3.1).

State x_p = [q8, q9, qd8, qd9, r (3), rd (3)], input u_p = rdd (2.25-2.26). Direct
simultaneous method on the equidistant grid (3.2) with N = 80 points over t1 = 2 s:

- variables y_p = [x_p^0; u_p^0; ...; x_p^{N-1}; u_p^{N-1}] (3.3), 13 N of them;
- cost (3.5) with the quadratic Lagrange function (3.6) (its factor 1/2 included), weights
  (3.13), references (3.14): x_r = x_p(t1), u_r = 0;
- trapezoidal collocation of (2.25) and the initial/final conditions (3.9)-(3.10) as the
  equality constraints (3.11);
- initial guess: linear interpolation between (3.9) and (3.10), zero input (3.1.3).

r0 is the tool position of the robot at its start posture (3.22), from the robot kinematics.
IPOPT with the exact Hessian replaces fmincon's interior-point method (Table 3.1); it finds
J_p = 34.0357 of Table 3.2 from the same guess.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from sip_physics import pendulum
from sip_physics import system
from sip_physics.parameters import ParameterSet

from .ocp_common import T1, StageStats, ipopt_options, solve_ipopt, time_grid, trapezoid_weights

N_DEFAULT = 80
N_X, N_U = 10, 3
Q_P = np.array([0, 0, 1, 1, 1, 1, 1, 1, 100, 100], dtype=float)  # (3.13a), diagonal
R_P = np.array([100, 1, 1], dtype=float)  # (3.13b), diagonal
Q_UPRIGHT = np.array([0.0, 0.0])  # q_eu (2.24a)
Q_HANGING = np.array([np.pi, 0.0])  # q_el (2.24b)


@dataclass
class CartesianSolution:
    """Solution of step 1: ``x`` (10 x N), ``u`` = rdd (3 x N) on the grid ``t``."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    r0: np.ndarray
    stats: StageStats

    def r_deviation(self) -> np.ndarray:
        """max_i |r^i - r0| per axis (m)."""
        return np.abs(self.x[4:7] - self.r0[:, None]).max(axis=1)

    def rdot_max(self) -> np.ndarray:
        """max_i |rd^i| per axis (m/s)."""
        return np.abs(self.x[7:10]).max(axis=1)

    def q9_max(self) -> float:
        return float(np.abs(self.x[1]).max())


def start_tool_position(pset: ParameterSet) -> np.ndarray:
    """r0: tool attachment point of the robot at the start posture q_r^0 (3.22), in m."""
    q = ca.SX.sym("q", 7)
    f = ca.Function("tool_position", [q], [system.tool_pose(q, pset.params)[:3, 3]])
    return np.array(f(pset.q0[:7])).ravel()


def boundary_states(r0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x_p(t0) (3.9) and x_p(t1) (3.10)."""
    z2, z3 = np.zeros(2), np.zeros(3)
    return np.r_[Q_HANGING, z2, r0, z3], np.r_[Q_UPRIGHT, z2, r0, z3]


def pendulum_rhs(pset: ParameterSet) -> ca.Function:
    """f_p(x_p, u_p) of (2.25) without disturbance, as one CSE'd CasADi function."""
    x = ca.SX.sym("x", N_X)
    u = ca.SX.sym("u", N_U)
    return ca.Function("f_p", [x, u], [pendulum.state_derivative(x, u, ca.SX.zeros(2), pset.params)],
                       ["x", "u"], ["xdot"], {"cse": True})


def build_nlp(pset: ParameterSet, n: int = N_DEFAULT, t1: float = T1):
    """The static problem (3.4): returns (nlp dict, grid, x_start, x_end)."""
    t = time_grid(n, t1)
    r0 = start_tool_position(pset)
    xs, xe = boundary_states(r0)
    f = pendulum_rhs(pset).map(n)
    # MX over a mapped SX function: building the solver takes 0.06 s instead of 0.8 s for
    # the fully expanded SX graph, and solving is as fast
    y = ca.MX.sym("y", (N_X + N_U) * n)  # (3.3): column i of Y is [x_p^i; u_p^i]
    Y = ca.reshape(y, N_X + N_U, n)
    X, U = Y[:N_X, :], Y[N_X:, :]
    F = f(X, U)
    dt = np.diff(t)
    w = trapezoid_weights(t)
    dX = X - xe
    lagrange = 0.5 * (ca.sum1(Q_P[:, None] * dX**2) + ca.sum1(R_P[:, None] * U**2))  # (3.6)
    J = ca.dot(lagrange.T, w)  # (3.5)
    half_dt = ca.DM(np.tile(dt / 2, (N_X, 1)))
    colloc = X[:, 1:] - X[:, :-1] - half_dt * (F[:, 1:] + F[:, :-1])
    g = ca.vertcat(ca.vec(colloc), X[:, 0] - xs, X[:, -1] - xe)  # (3.11)
    return {"x": y, "f": J, "g": g}, t, xs, xe, r0


def initial_guess(t: np.ndarray, xs: np.ndarray, xe: np.ndarray) -> np.ndarray:
    """Linear interpolation between (3.9) and (3.10), zero input."""
    s = (t - t[0]) / (t[-1] - t[0])
    X = xs[:, None] + (xe - xs)[:, None] * s[None, :]
    return np.vstack([X, np.zeros((N_U, t.size))]).T.ravel()


def solve_cartesian(pset: ParameterSet, n: int = N_DEFAULT, t1: float = T1, verbose: bool = False,
                    ipopt: dict | None = None) -> CartesianSolution:
    """Solve step 1; ``ipopt`` overrides IPOPT options (e.g. ``{"max_iter": 1}``).

    Raises :class:`~pyfmu_controllers.ocp_common.SolverFailure` with IPOPT's status.
    """
    t_build = time.perf_counter()
    nlp, t, xs, xe, r0 = build_nlp(pset, n, t1)
    solver = ca.nlpsol("cartesian", "ipopt", nlp, ipopt_options(verbose, ipopt))
    build = time.perf_counter() - t_build
    ng = nlp["g"].numel()
    res = solve_ipopt("cartesian", solver, n, initial_guess(t, xs, xe), -np.inf, np.inf, np.zeros(ng),
                      np.zeros(ng), verbose=verbose, build_seconds=build)
    Y = res.x.reshape(n, N_X + N_U).T
    return CartesianSolution(t=t, x=Y[:N_X], u=Y[N_X:], r0=r0, stats=res.stats)
