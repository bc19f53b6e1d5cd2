"""Sensor model (thesis 5.1, 5.2, 6.1.3-6.1.4) as a discrete law, and its numpy reference.

Per joint i = 1..9, every effect switchable by parameter (defaults: ideal sensors):

- quantization (``quantize[i]`` = 1; the thesis quantizes q8, q9, 14-bit encoders, 5.1):
  ``Q(q) = delta * floor(q / delta + 1/2)``, ``delta = 2 pi / 2^encoder_bits`` (round to the
  nearest step, halves upwards; |Q(q) - q| <= delta/2);
- calibration offset (5.8) added after quantization: ``q_meas = Q(q) + q_offset[i]``;
- velocity (``velocity_filter`` = 1): the zero-order-hold discretized D-T1 filter
  G(s) = s / (T1 s + 1) of the measured angle, (6.2)-(6.3):

      qd_k      = x_k + c q_k
      x_{k+1}   = e x_k - c (1 - e) q_k,     e = exp(-Ts/T1),     x_0 = -c q_0 (qd_0 = 0)

  with ``c = (1 - e)/Ts`` as printed in (6.2) (``dt1_exact_zoh`` = 0: unit gain for ramps, the
  sampled ramp response of G is reproduced exactly, qd_k = 1 - e^k for q = t) or ``c = 1/T1``
  (``dt1_exact_zoh`` = 1: the exact step-invariant ZOH equivalent of G, whose step response
  is the sampled (1/T1) e^{-t/T1}); the two differ by the factor T1 (1 - e)/Ts = 0.9674;
  ``velocity_filter`` = 0 passes the true qd through.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from . import weights as W
from fmu_build.checks import Range, positive
from fmu_build.contract import INTEGER, Component, Signals

from .laws import ANGLE, RATE, sampled_law

N_Q = 9


def sensor_law(Ts: float = W.TS, quantize_joints=(), offsets=None, velocity_filter: bool = False,
               dt1_exact_zoh: bool = False) -> Component:
    """Sensor law; the arguments set the parameter defaults (all effects off by default)."""
    qflag = np.zeros(N_Q)
    for j in quantize_joints:
        qflag[j - 1] = 1.0
    u = Signals("input")
    q = u.vector("q", N_Q, "rad", "true angle (from the plant) of joint", labels=ANGLE)
    qd = u.vector("qd", N_Q, "rad/s", "true velocity (from the plant) of joint", labels=RATE)
    xs = Signals("state")
    init = xs.flag("initialized", "true after the first sample, false before (the filter state is then "
                   "initialized by 6.3)", False)
    xf = xs.vector("x_filter", N_Q, "rad/s", "state x_qd of the D-T1 velocity filter (6.2) of joint", 0.0)
    p = Signals("parameter")
    qz = p.vector("quantize", N_Q, "", "true: quantize the measured angle of joint", qflag, "5.1: joints 8, 9",
                  type="Boolean", labels={8: "pendulum angle 1", 9: "pendulum angle 2"})
    bits = p.scalar("encoder_bits", "", "encoder resolution in bits per revolution (quantization step 2 pi / 2^bits)",
                    W.ENCODER_BITS, "5.1, 6.1.3", type=INTEGER)
    off = p.vector("q_offset", N_Q, "rad", "calibration offset added to the measured angle of joint",
                   np.zeros(N_Q) if offsets is None else offsets, "(5.8) for the calibration scenario")
    filt = p.flag("velocity_filter", "true: measured velocities from the D-T1 filter (6.2); false: the true "
                  "velocities", velocity_filter, "5.1, 6.1.4")
    T1 = p.scalar("T1", "s", "time constant of the D-T1 filter (5.2)", W.DT1_TIME_CONSTANT, "5.1, 6.1.4")
    exact = p.flag("dt1_exact_zoh", "false: the D-T1 filter as printed in (6.2); true: the exact zero-order-hold "
                   "equivalent of (5.2)", dt1_exact_zoh, "6.1.4")
    t = ca.SX.sym("t")

    delta = 2 * ca.pi / 2 ** bits
    q_meas = ca.if_else(qz > 0.5, delta * ca.floor(q / delta + 0.5), q) + off
    e = ca.exp(-Ts / T1)
    c = ca.if_else(exact > 0.5, 1 / T1, (1 - e) / Ts)
    x_eff = ca.if_else(init > 0.5, xf, -c * q_meas)  # (6.3a) at the first sample
    qd_filt = x_eff + c * q_meas  # (6.2a)
    qd_meas = ca.if_else(filt > 0.5, qd_filt, qd)
    xd_next = ca.vertcat(1, e * x_eff - c * (1 - e) * q_meas)  # (6.2b)
    y = ca.vertcat(q_meas, qd_meas)
    ys = Signals("output")
    ys.vector("q_meas", N_Q, "rad", "measured angle of joint", labels=ANGLE)
    ys.vector("qd_meas", N_Q, "rad/s", "measured (filtered) velocity of joint", labels=RATE)
    checks = [positive(T1, "T1"), Range(expr=bits, name="encoder_bits", lo=1.0)]
    return sampled_law("Sensors", "Sensor model: encoder quantization, calibration offsets and D-T1 velocity filter "
                       "of the measured joint angles and velocities", Ts, t, xs, u, p, ys, y, xd_next, checks=checks)


PRESETS = {
    "ideal": {},
    "quantized_filtered": {"quantize_joints": (8, 9), "velocity_filter": True},  # 5.1, Figs 5.4-5.5
    "calibration_offsets": {"offsets": W.CALIBRATION_OFFSETS},  # 5.2, Fig 5.8
}


def reference_step(xd, u, prm: dict, Ts: float = W.TS):
    """numpy version of the sensor law; returns ``(y, xd_next)``. ``u`` = [q, qd] of n joints
    each (the FMU's n = 9; :func:`dt1_filter` steps it with any n)."""
    n = len(u) // 2
    q, qd = np.asarray(u[:n], float), np.asarray(u[n:2 * n], float)
    init, xf = xd[0], np.asarray(xd[1:], float)
    delta = 2 * np.pi / 2.0 ** prm["encoder_bits"]
    qm = np.where(prm["quantize"] > 0.5, delta * np.floor(q / delta + 0.5), q) + prm["q_offset"]
    e = np.exp(-Ts / prm["T1"])
    c = 1 / prm["T1"] if prm["dt1_exact_zoh"] > 0.5 else (1 - e) / Ts
    x = xf if init > 0.5 else -c * qm
    qdm = x + c * qm if prm["velocity_filter"] > 0.5 else qd
    return np.r_[qm, qdm], np.r_[1.0, e * x - c * (1 - e) * qm]


def dt1_filter(q, Ts: float = W.TS, T1: float = W.DT1_TIME_CONSTANT, exact_zoh: bool = False,
               extra_samples: int = 0) -> np.ndarray:
    """The D-T1 velocity filter (6.2)-(6.3) of the Sensors FMU, offline, on the sampled angles
    ``q`` [N, n] (row k at t_k = k Ts, quantization and offsets off): returns qd_meas [N, n],
    started at rest as the FMU is (x_0 = -c q_0, (6.3): qd_0 = 0), by stepping
    :func:`reference_step` (``e = exp(-Ts/T1)``, ``c = (1 - e)/Ts`` or ``1/T1`` with
    ``exact_zoh``). ``extra_samples`` > 0 appends that many rows with q held at its last row
    (the filter's decay after the trajectory's end)."""
    q = np.atleast_2d(np.asarray(q, float))
    if q.ndim != 2 or q.shape[0] < 1:
        raise ValueError(f"dt1_filter: q must be [N, n] with N >= 1, got shape {q.shape}")
    if not (T1 > 0 and np.isfinite(T1)):
        raise ValueError(f"dt1_filter: T1 must be positive and finite (value = {T1})")
    if int(extra_samples) != extra_samples or extra_samples < 0:
        raise ValueError(f"dt1_filter: extra_samples must be a non-negative integer (value = {extra_samples})")
    if extra_samples:
        q = np.vstack([q, np.repeat(q[-1:], int(extra_samples), axis=0)])
    n = q.shape[1]
    prm = {"encoder_bits": 14.0, "quantize": 0.0, "q_offset": 0.0, "T1": T1,
           "dt1_exact_zoh": float(exact_zoh), "velocity_filter": 1.0}
    xd, rates = np.zeros(n + 1), np.zeros(n)  # xd[0] = 0: not initialized, (6.3) at the first row
    out = np.empty_like(q)
    for k in range(q.shape[0]):
        y, xd = reference_step(xd, np.r_[q[k], rates], prm, Ts)
        out[k] = y[n:]
    return out
