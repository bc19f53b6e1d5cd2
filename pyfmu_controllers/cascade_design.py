"""Offline design of the cascade stabilizer's outer loop (thesis 4.2.1) and its gain variants.

The pendulum with Cartesian acceleration input (2.25) is linearized at the upright posture
(2.24a) with the tool attachment point at rest at its start position r0 (4.9)-(4.10); the
selection matrices (4.12), (4.14) split it into the (q8, rdd_y) and (q9, rdd_x) subsystems
(4.11), (4.13) with states [dq, qd, dr, rd]; each is discretized by zero-order hold at
Ts = 1 ms (4.15a-b) and extended by the integrator r_I^{k+1} = r_I^k + Ts dr^k (4.15c-d);
``control.dlqr`` gives the gain, returned in the thesis's sign: rdd_d = k^T [dx; r_I] (4.16).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import control
import numpy as np

from sip_physics import pendulum, system
from sip_physics.parameters import ParameterSet, load_parameter_set

from . import weights as W
from .tvlqr import zoh

# Rows of x_p = [q8, q9, qd8, qd9, r_x, r_y, r_z, rd_x, rd_y, rd_z] (2.26) kept by V^T.
V_Q8_ROWS = (0, 2, 5, 8)  # (4.12): q8, qd8, r_y, rd_y
V_Q9_ROWS = (1, 3, 4, 7)  # (4.14): q9, qd9, r_x, rd_x
V_RY = np.array([[0.0], [1.0], [0.0]])  # (4.12)
V_RX = np.array([[1.0], [0.0], [0.0]])  # (4.14)


def selection_matrix(rows) -> np.ndarray:
    """V (10 x 4) with V^T x_p = x_p[rows], as in (4.12) / (4.14)."""
    V = np.zeros((10, len(rows)))
    for j, r in enumerate(rows):
        V[r, j] = 1.0
    return V


V_Q8 = selection_matrix(V_Q8_ROWS)
V_Q9 = selection_matrix(V_Q9_ROWS)


def start_position(pset: ParameterSet | None = None) -> np.ndarray:
    """r0: the tool attachment point at the robot start position q_r^0 (3.22)."""
    pset = pset or load_parameter_set()
    T = ca.evalf(system.tool_pose(ca.DM(pset.q0[:7]), pset.params))
    return np.array(T)[:3, 3]


def upright_linearization(pset: ParameterSet | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A_p (10 x 10), B_p (10 x 3) of (4.9)-(4.10) at q8 = q9 = 0, r = r0, rd = 0, rdd = 0."""
    pset = pset or load_parameter_set()
    x_e = np.concatenate([[0.0, 0.0, 0.0, 0.0], start_position(pset), [0.0, 0.0, 0.0]])
    A, B, _ = pendulum.linearization(pset.params)(x_e, np.zeros(3), np.zeros(2))
    return np.array(A), np.array(B)


@dataclass
class Subsystem:
    """One outer-loop subsystem: continuous (4.11)/(4.13), ZOH (4.15a-b), with integrator (4.15c-d)."""

    name: str  # "q8" or "q9"
    A: np.ndarray  # 4 x 4
    B: np.ndarray  # 4 x 1
    Phi: np.ndarray  # 4 x 4
    Gamma: np.ndarray  # 4 x 1
    Phi_I: np.ndarray  # 5 x 5
    Gamma_I: np.ndarray  # 5 x 1


def subsystems(pset: ParameterSet | None = None, Ts: float = W.TS) -> dict[str, Subsystem]:
    A_p, B_p = upright_linearization(pset)
    out = {}
    for name, V, Vr in (("q8", V_Q8, V_RY), ("q9", V_Q9, V_RX)):
        A = V.T @ A_p @ V  # (4.11b) / (4.13b)
        B = V.T @ B_p @ Vr  # (4.11c) / (4.13c)
        Phi, Gamma = zoh(A, B, Ts)
        Phi_I = np.zeros((5, 5))
        Phi_I[:4, :4] = Phi
        Phi_I[4, 2] = Ts  # integrator of dr (4.15c-d)
        Phi_I[4, 4] = 1.0
        Gamma_I = np.vstack([Gamma, [[0.0]]])
        out[name] = Subsystem(name, A, B, Phi, Gamma, Phi_I, Gamma_I)
    return out


def check_weights(weights: dict[str, W.LQRWeights]) -> None:
    """Refuse LQR weights of (4.16) that are not a valid LQR problem: for each subsystem
    ``q8`` and ``q9``, Q must be a finite symmetric positive semi-definite 5 x 5 matrix and R a
    finite symmetric positive definite 1 x 1 matrix. A ValueError names the subsystem, the
    matrix and the offending value."""
    for name in ("q8", "q9"):
        if name not in weights:
            raise ValueError(f"cascade LQR weights: subsystem {name!r} missing (expected keys 'q8', 'q9')")
        w = weights[name]
        for label, M, shape, definite in (("Q", w.Q, (5, 5), False), ("R", w.R, (1, 1), True)):
            M = np.asarray(M, dtype=float)
            where = f"cascade LQR weights[{name!r}].{label}"
            if M.shape != shape:
                raise ValueError(f"{where}: shape {M.shape}, expected {shape}")
            if not np.all(np.isfinite(M)):
                raise ValueError(f"{where}: not finite ({M.tolist()})")
            if not np.allclose(M, M.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(M).max())):
                raise ValueError(f"{where}: not symmetric ({M.tolist()})")
            ev = np.linalg.eigvalsh(M)
            tol = 1e-12 * max(1.0, np.abs(ev).max())
            if definite and ev.min() <= 0.0:
                raise ValueError(f"{where}: not positive definite (smallest eigenvalue {ev.min():g}), "
                                 "expected R > 0")
            if not definite and ev.min() < -tol:
                raise ValueError(f"{where}: not positive semi-definite (smallest eigenvalue {ev.min():g}), "
                                 "expected Q >= 0")


def outer_gains(weights: dict[str, W.LQRWeights] = W.CASCADE_LQR_SIMULATION, pset: ParameterSet | None = None,
                Ts: float = W.TS) -> dict[str, np.ndarray]:
    """k_q8, k_q9 (5 each) of (4.16) from dlqr with the given weights ((5.4), (6.5) or the
    push-tuned weights of docs/push-tuning.md); weights that are no LQR problem are refused
    (:func:`check_weights`)."""
    check_weights(weights)
    subs = subsystems(pset, Ts)
    out = {}
    for name, s in subs.items():
        K, _, _ = control.dlqr(s.Phi_I, s.Gamma_I, weights[name].Q, weights[name].R)
        out[name] = -np.asarray(K).ravel()
    return out


def diagonal_weights(q_angle: float, q_rate: float, q_position: float, q_velocity: float,
                     q_integral: float, r: float, source: str) -> dict[str, W.LQRWeights]:
    """The same diagonal weights for both subsystems of (4.16), in the order of their state
    [dq, qd, dr, rd, r_I] (the form of (5.4) and (6.5)), checked by :func:`check_weights`."""
    Q = np.diag([q_angle, q_rate, q_position, q_velocity, q_integral]).astype(float)
    R = np.array([[r]], dtype=float)
    w = {n: W.LQRWeights(Q.copy(), R.copy(), source) for n in ("q8", "q9")}
    check_weights(w)
    return w


def hand_tuned_gains() -> dict[str, np.ndarray]:
    """(6.6) in the sign convention of (4.16) (see :data:`weights.CASCADE_GAINS_HAND_TUNED`)."""
    return {"q8": W.CASCADE_GAINS_HAND_TUNED.copy(), "q9": W.CASCADE_GAINS_HAND_TUNED.copy()}


def variant_gains(variant: str = "simulation", pset: ParameterSet | None = None) -> dict[str, np.ndarray]:
    """Outer gains of a named variant: ``simulation`` (5.4), ``experiment`` (6.6, hand-tuned),
    ``experiment_dlqr`` (6.5)."""
    if variant == "simulation":
        return outer_gains(W.CASCADE_LQR_SIMULATION, pset)
    if variant == "experiment":
        return hand_tuned_gains()
    if variant == "experiment_dlqr":
        return outer_gains(W.CASCADE_LQR_EXPERIMENT, pset)
    raise ValueError(f"unknown cascade variant {variant!r} (simulation, experiment, experiment_dlqr)")


def closed_loop_eigenvalues(gains: dict[str, np.ndarray], pset: ParameterSet | None = None,
                            Ts: float = W.TS) -> dict[str, np.ndarray]:
    """Eigenvalues of Phi_I + Gamma_I k^T for each subsystem."""
    subs = subsystems(pset, Ts)
    return {name: np.linalg.eigvals(s.Phi_I + s.Gamma_I @ np.asarray(gains[name])[None, :])
            for name, s in subs.items()}
