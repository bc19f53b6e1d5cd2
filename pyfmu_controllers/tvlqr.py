"""Offline design of the time-variant LQR of the swing-up (thesis section 4.1).

Pipeline for a trajectory ``(t, x_d [N, 18], u_d [N, 7])`` at Ts = 1 ms:

1. linearize the rigid 9-DOF model (2.43) at every node, ``A_k = df/dx``, ``B_k = df/du`` (4.6),
   with :func:`sip_physics.system.linearization` mapped over all nodes at once;
2. discretize by zero-order hold (4.7): ``Phi_k = e^{A_k Ts}``, ``Gamma_k = int_0^Ts e^{A_k s} ds B_k``,
   as the top blocks of the matrix exponential of ``[[A_k, B_k], [0, 0]] Ts`` (batched expm);
3. terminal gain and cost from the stationary solution (4.4) at the last node
   (``control.dlqr``), then the backward Riccati recursion (4.2b-c) for k = N-2, ..., 0.

Sign convention of the thesis (4.2b, 4.8): ``u = u_d + K_k (x - x_d)`` with
``K_k = -(R + G'P_{k+1}G)^-1 G'P_{k+1} Phi``. Gains are returned as an array [N, 7, 18].
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import control
import numpy as np
import scipy.linalg

from sip_physics import dynamics as dyn
from sip_physics import system
from sip_physics.parameters import ParameterSet, load_parameter_set

from .weights import TS, TVLQR_SIMULATION, LQRWeights

N_X = 18
N_U = 7


@dataclass
class TVLQRDesign:
    """Result of :func:`design_tvlqr`. Arrays are indexed by the node k = 0..N-1."""

    t: np.ndarray  # [N]
    x_d: np.ndarray  # [N, 18]
    u_d: np.ndarray  # [N, 7]
    K: np.ndarray  # [N, 7, 18], u = u_d + K (x - x_d)
    P: np.ndarray  # [N, 18, 18], Riccati solution P_k (P_{N-1} stationary)
    Phi: np.ndarray  # [N, 18, 18]
    Gamma: np.ndarray  # [N, 18, 7]
    weights: LQRWeights
    Ts: float
    timing: dict[str, float] = field(default_factory=dict)

    @property
    def N(self) -> int:
        return len(self.t)

    def table(self) -> np.ndarray:
        """Per-sample data rows ``[x_d (18), u_d (7), K row-major (126)]`` for the TVLQR law
        (column names: :func:`pyfmu_controllers.tvlqr_law.table_column_names`)."""
        return np.hstack([self.x_d, self.u_d, self.K.reshape(self.N, -1)])


def linearize_along(x_d: np.ndarray, u_d: np.ndarray, pset: ParameterSet | None = None,
                    friction: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A [N, 18, 18] and B [N, 18, 7] of (4.6b-c) at every node (one mapped CasADi call)."""
    pset = pset or load_parameter_set()
    x_d = np.atleast_2d(np.asarray(x_d, float))
    u_d = np.atleast_2d(np.asarray(u_d, float))
    N = x_d.shape[0]
    if x_d.shape != (N, N_X) or u_d.shape != (N, N_U):
        raise ValueError(f"x_d must be [N, {N_X}] and u_d [N, {N_U}], got {x_d.shape} and {u_d.shape}")
    lin = system.linearization(pset.params, friction=friction).map(N)
    A, B = lin(x_d.T, u_d.T)
    A = np.array(A).reshape(N_X, N, N_X).transpose(1, 0, 2)
    B = np.array(B).reshape(N_X, N, N_U).transpose(1, 0, 2)
    return A, B


def expm_batched(M: np.ndarray, order: int = 12) -> np.ndarray:
    """Matrix exponential of a stack [N, n, n] by scaling and squaring of the Taylor series.

    All matrices are scaled by one power of two to a 1-norm <= 1/4, so the truncation error of
    the order-12 series is below 0.25^13 / 13! ~ 2e-18 (relative); then squared back. Only
    stacked matrix products, which stay fast on a loaded machine (scipy's batched expm can be
    slowed down by an order of magnitude by BLAS threads competing for the cores).
    """
    M = np.asarray(M, float)
    norm = np.abs(M).sum(axis=-2).max() if M.size else 0.0
    s = max(0, int(np.ceil(np.log2(norm / 0.25)))) if norm > 0 else 0
    X = M / 2.0 ** s
    E = np.broadcast_to(np.eye(M.shape[-1]), M.shape).copy()
    term = E.copy()
    for k in range(1, order + 1):
        term = (term @ X) / k
        E += term
    for _ in range(s):
        E = E @ E
    return E


def zoh(A: np.ndarray, B: np.ndarray, Ts: float = TS, method: str = "taylor") -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization (4.7) of one system (A [n, n]) or a batch (A [N, n, n]):
    the top blocks of expm([[A, B], [0, 0]] Ts). ``method``: ``"taylor"`` (:func:`expm_batched`)
    or ``"scipy"`` (``scipy.linalg.expm``)."""
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    single = A.ndim == 2
    if single:
        A, B = A[None], B[None]
    N, n, m = B.shape
    M = np.zeros((N, n + m, n + m))
    M[:, :n, :n] = A * Ts
    M[:, :n, n:] = B * Ts
    if method == "taylor":
        E = expm_batched(M)
    elif method == "scipy":
        E = scipy.linalg.expm(M)
    else:
        raise ValueError(f"unknown ZOH method {method!r} (taylor, scipy)")
    Phi, Gamma = E[:, :n, :n], E[:, :n, n:]
    return (Phi[0], Gamma[0]) if single else (Phi, Gamma)


def riccati_step(Phi: np.ndarray, Gamma: np.ndarray, Q: np.ndarray, R: np.ndarray, P_next: np.ndarray):
    """One step of (4.2b-c): returns ``(K_k, P_k)`` from ``P_{k+1}``."""
    GP = Gamma.T @ P_next
    S = R + GP @ Gamma  # R + G'PG
    GPPhi = GP @ Phi  # G'P Phi
    K = -scipy.linalg.solve(S, GPPhi, assume_a="pos")
    P = Q + Phi.T @ P_next @ Phi + GPPhi.T @ K  # Q + Phi'P Phi - (G'P Phi)' S^-1 (G'P Phi)
    return K, 0.5 * (P + P.T)


def riccati_backward(Phi: np.ndarray, Gamma: np.ndarray, Q: np.ndarray, R: np.ndarray,
                     P_terminal: np.ndarray, K_terminal: np.ndarray | None = None):
    """Backward recursion (4.2) over a batch of systems [N, n, n], [N, n, m].

    ``P[N-1] = P_terminal``; ``K[N-1] = K_terminal`` (default: one step (4.2b) from P_terminal);
    ``K[k], P[k]`` from ``P[k+1]`` for k = N-2..0.
    """
    N, n, m = Gamma.shape
    K = np.empty((N, m, n))
    P = np.empty((N, n, n))
    P[N - 1] = P_terminal
    K[N - 1] = K_terminal if K_terminal is not None else riccati_step(Phi[N - 1], Gamma[N - 1], Q, R, P_terminal)[0]
    for k in range(N - 2, -1, -1):
        K[k], P[k] = riccati_step(Phi[k], Gamma[k], Q, R, P[k + 1])
    return K, P


def stationary_lqr(Phi: np.ndarray, Gamma: np.ndarray, Q: np.ndarray, R: np.ndarray):
    """Stationary solution (4.4) with python-control's dlqr, in the thesis's sign: ``(K, P)``."""
    K, P, _ = control.dlqr(Phi, Gamma, Q, R)
    return -np.asarray(K), np.asarray(P)


def design_tvlqr(t, x_d, u_d, weights: LQRWeights = TVLQR_SIMULATION, pset: ParameterSet | None = None,
                 Ts: float = TS, friction: bool = False) -> TVLQRDesign:
    """TVLQR gains along a trajectory with nodes every ``Ts`` (4.1)-(4.8)."""
    t = np.asarray(t, float).ravel()
    x_d = np.asarray(x_d, float)
    u_d = np.asarray(u_d, float)
    N = len(t)
    if N < 2:
        raise ValueError("the trajectory needs at least two nodes")
    if x_d.shape != (N, N_X) or u_d.shape != (N, N_U):
        raise ValueError(f"x_d must be [{N}, {N_X}] and u_d [{N}, {N_U}], got {x_d.shape} and {u_d.shape}")
    dt = np.diff(t)
    if np.max(np.abs(dt - Ts)) > 1e-9:
        raise ValueError(f"trajectory nodes must be spaced Ts = {Ts} s apart (got spacing {dt.min()}..{dt.max()})")
    if not (np.all(np.isfinite(x_d)) and np.all(np.isfinite(u_d))):
        raise ValueError("trajectory contains NaN or Inf")
    timing = {}
    t0 = time.perf_counter()
    A, B = linearize_along(x_d, u_d, pset, friction)
    timing["linearize"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    Phi, Gamma = zoh(A, B, Ts)
    timing["zoh"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    Q, R = np.asarray(weights.Q, float), np.asarray(weights.R, float)
    K_inf, P_inf = stationary_lqr(Phi[-1], Gamma[-1], Q, R)
    timing["dlqr"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    K, P = riccati_backward(Phi, Gamma, Q, R, P_inf, K_inf)
    timing["riccati"] = time.perf_counter() - t0
    timing["total"] = sum(timing.values())
    return TVLQRDesign(t=t, x_d=x_d, u_d=u_d, K=K, P=P, Phi=Phi, Gamma=Gamma, weights=weights, Ts=Ts, timing=timing)


def demo_trajectory(pset: ParameterSet | None = None, N: int = 2001, Ts: float = TS, acceleration: float = 2.0,
                    frequency: float = 1.0, hanging: bool = True):
    """A smooth, dynamically consistent stand-in for the swing-up trajectory (tests, benchmarks).

    The rigid model (2.43) integrated by RK4 at ``Ts`` with a zero-order-held torque
    ``u_k = g_s(q_k)[1..7] + diag(D_s(q_0))[1..7] (a cos(2 pi f t_k) s - 25 (q_k - q_0) - 10 qd_k)``
    (``a = acceleration``, ``s = [1, -1, 1, -1, 1, -1, 1]``: a gravity-compensated weak PD
    around the start position plus a sinusoidal acceleration), from the robot start position
    (3.22) with the pendulum hanging (2.24b) or (``hanging=False``) upright.
    Returns ``(t [N], x_d [N, 18], u_d [N, 7])``.
    """
    pset = pset or load_parameter_set()
    P = pset.params
    x = ca.SX.sym("x", 18)
    tk = ca.SX.sym("t")
    q0 = np.array(pset.q0, float)
    q0[7], q0[8] = (np.pi, 0.0) if hanging else (0.0, 0.0)
    D0 = np.array(ca.evalf(dyn.composite_mass_matrix(system.joints(ca.SX(ca.DM(q0)), P))))
    d0 = ca.DM(np.diag(D0)[:7])
    signs = ca.DM([1, -1, 1, -1, 1, -1, 1])
    grav = system.bias_forces(x[:9], ca.SX.zeros(9), None, P)[:7]
    acc = acceleration * ca.cos(2 * np.pi * frequency * tk) * signs - 25.0 * (x[:7] - q0[:7]) - 10.0 * x[9:16]
    u = grav + d0 * acc
    uh = ca.SX.sym("uh", 7)
    xs = ca.SX.sym("xs", 18)
    rhs = ca.Function("rhs", [xs, uh], [system.state_derivative(xs, uh, ca.SX.zeros(2), P, friction=False)])
    k1 = rhs(x, u)
    k2 = rhs(x + Ts / 2 * k1, u)
    k3 = rhs(x + Ts / 2 * k2, u)
    k4 = rhs(x + Ts * k3, u)
    x_next = x + Ts / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    step = ca.Function("step", [x, tk], [x_next, u])
    x0 = np.concatenate([q0, np.zeros(9)])
    t = np.arange(N) * Ts
    sim = step.mapaccum("sim", N)
    X, U = sim(x0, t[None, :])
    X = np.hstack([x0[:, None], np.array(X)[:, :-1]]).T
    return t, X, np.array(U).T
