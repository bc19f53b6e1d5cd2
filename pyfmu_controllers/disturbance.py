"""Rectangular disturbance force pulses on F_ext (thesis 5.3) as a discrete law.

Pulse i acts with ``(F_x[i], F_y[i])`` on the rod end (2.18) for ``t_start[i] <= t <
t_start[i] + duration[i]``; the edges are taken at half a sample before the nominal times so
that on the 1 ms grid a pulse covers exactly round(duration / Ts) samples whatever the
floating-point rounding of t_k (its sampled integral is exactly amplitude x duration). Pulses
add up. Defaults: (5.3), 0.1 N x 50 ms along +x0 at 5 s and along +y0 at 8 s; further slots
have zero amplitude.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from fmu_build.checks import nonnegative
from fmu_build.contract import Component, Signals

from . import weights as W
from .laws import sampled_law

N_PULSES = 4


def disturbance_law(pulses=W.DISTURBANCE_PULSES_SIMULATION, n_pulses: int = N_PULSES, Ts: float = W.TS) -> Component:
    if len(pulses) > n_pulses:
        raise ValueError(f"at most {n_pulses} pulses, got {len(pulses)}")
    slots = list(pulses) + [W.Pulse(0.0, 0.0, 0.0, 0.0)] * (n_pulses - len(pulses))
    p = Signals("parameter")
    src = "thesis (5.3)"
    ts = p.vector("t_start", n_pulses, "s", "start time of pulse", [s.t_start for s in slots], src)
    dur = p.vector("duration", n_pulses, "s", "duration of pulse", [s.duration for s in slots], src)
    Fx = p.vector("F_x", n_pulses, "N", "force along x0 of pulse", [s.F_x for s in slots], src)
    Fy = p.vector("F_y", n_pulses, "N", "force along y0 of pulse", [s.F_y for s in slots], src)
    t = ca.SX.sym("t")
    on = ca.logic_and(t >= ts - Ts / 2, t < ts + dur - Ts / 2)
    y = ca.vertcat(ca.sum1(on * Fx), ca.sum1(on * Fy))
    ys = Signals("output")
    ys.vector("F_ext", 2, "N", "disturbance force on the rod end (2.18), 1 = along x0, 2 = along y0, component")
    bounds = [nonnegative(dur[i], f"duration[{i + 1}]") for i in range(n_pulses)]
    return sampled_law("Disturbance", "Rectangular disturbance force pulses on the rod end F_ext (thesis 5.3)", Ts, t,
                       Signals("state"), Signals("input"), p, ys, y, ca.SX(0, 1), checks=bounds)


def reference_force(t: float, prm: dict, Ts: float = W.TS) -> np.ndarray:
    on = (t >= prm["t_start"] - Ts / 2) & (t < prm["t_start"] + prm["duration"] - Ts / 2)
    return np.array([np.sum(prm["F_x"] * on), np.sum(prm["F_y"] * on)])
