"""The switch between swing-up TVLQR and cascade (thesis 4.3) as a discrete law, and its reference.

After the TVLQR reports ``finished`` (t >= t1), the supervisor waits for a sample k_f at which
the tool attachment point crosses r0_y (sign change of r_y - r0_y between the previous and the
current sample, a zero counting as a crossing) while |q8| < 2 deg and |q9| < 2 deg (4.30);
optionally the switch is forced at ``t_force`` (>= 0; 5.2 forced it at 2.5 s). Then (4.31)

    tau = u_su                                           k <  k_f
    tau = w u_cart + (1 - w) u_su,  w = Ts (k - k_f)/T_f  k_f <= k < k_f + T_f/Ts
    tau = u_cart                                         k >= k_f + T_f/Ts

``enable`` (to the cascade) is 1 from k_f + 1 on and depends on the state only (no direct
feedthrough, so the loop supervisor -> cascade -> supervisor is not algebraic). ``phase`` is
0 (swing-up), 1 (fading), 2 (cascade). r_y comes from the forward kinematics of the measured q,
r0 = FK(q_r0).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from sip_physics import kinematics as kin
from sip_physics.parameters import ParameterSet, load_parameter_set

from . import weights as W
from fmu_build.checks import nonnegative, positive
from fmu_build.contract import INTEGER, Component, Signals

from .laws import ANGLE, sampled_law

N_Q = 9
N_R = 7
STATE_NAMES = ["n_switch", "e_prev", "has_prev"]


def supervisor_law(pset: ParameterSet | None = None, Ts: float = W.TS, t_force: float = -1.0) -> Component:
    pset = pset or load_parameter_set()
    u = Signals("input")
    finished = u.flag("finished", "true once the swing-up trajectory is over (from the TVLQR)")
    q = u.vector("q_meas", N_Q, "rad", "measured angle of joint", labels=ANGLE)
    tau_su = u.vector("tau_su", N_R, "N.m", "torque u_su of the swing-up TVLQR, joint")
    tau_cart = u.vector("tau_cart", N_R, "N.m", "torque u_cart of the cascade stabilizer, joint")
    xs = Signals("state")
    n_sw = xs.scalar("n_switch", "", "number of samples since the switch, k - k_f (-1 before the switch)", -1.0,
                     type=INTEGER)
    e_prev = xs.scalar("e_prev", "m", "tool position error r_y - r0_y at the previous sample (4.30)", 0.0)
    has_prev = xs.flag("has_prev", "true once e_prev holds a sample", False)
    p = Signals("parameter")
    T_f = p.scalar("T_f", "s", "fade time T_f (4.31)", W.FADE_TIME, "thesis 4.3")
    q_max = p.scalar("q_switch_max", "rad", "switch only while |q8|, |q9| < q_switch_max (4.30)",
                     W.SWITCH_ANGLE_MAX, "thesis (4.30): 2 deg")
    band = p.scalar("r_y_band", "m", "also switch once |r_y - r0_y| <= r_y_band (0: the zero crossing of "
                    "4.3 only; quantized angles can leave a steady offset that never crosses)", 0.0,
                    "project extension, default off")
    t_f = p.scalar("t_force", "s", "forced switch time (negative: off; 5.2 used 2.5 s)", t_force, "thesis 5.2")
    q_r0 = p.vector("q_r0", N_R, "rad", "robot start position q_r^0 (3.22), r0 = FK(q_r0), joint", pset.q0[:N_R],
                    "thesis (3.22)")
    P = p.add_model_parameters(pset)
    t = ca.SX.sym("t")

    e = kin.tool_position(q, P.d)[1] - kin.tool_position(q_r0, P.d)[1]
    crossing = ca.logic_or(ca.logic_and(has_prev > 0.5, e_prev * e <= 0), ca.fabs(e) <= band)
    ready = ca.logic_and(ca.logic_and(finished >= 0.5, crossing),
                         ca.logic_and(ca.fabs(q[7]) < q_max, ca.fabs(q[8]) < q_max))
    forced = ca.logic_and(t_f >= 0, t >= t_f - Ts / 2)
    switched = n_sw > -0.5
    n = ca.if_else(switched, n_sw, ca.if_else(ca.logic_or(ready, forced), 0, -1))
    w = ca.if_else(n >= 0, ca.fmin(n * Ts / T_f, 1), 0)
    tau = w * tau_cart + (1 - w) * tau_su
    enable = ca.if_else(n_sw > 0.5, 1, 0)
    phase = ca.if_else(n < 0, 0, ca.if_else(w < 1, 1, 2))
    y = ca.vertcat(tau, enable, phase, w)
    xd_next = ca.vertcat(ca.if_else(n >= 0, n + 1, -1), e, 1)
    ys = Signals("output")
    ys.vector("tau", N_R, "N.m", "joint torque to the plant (4.31), joint")
    ys.flag("enable", "true from the sample after the switch k_f on: enables the cascade (4.3)")
    ys.scalar("phase", "", "0 swing-up, 1 fading, 2 cascade", type=INTEGER)
    ys.scalar("fade", "", "fade weight w of u_cart in the torque (4.31), 0 to 1")
    checks = [positive(T_f, "T_f"), positive(q_max, "q_switch_max"), nonnegative(band, "r_y_band")]
    return sampled_law("Supervisor", "Supervisor: switches from the swing-up TVLQR to the cascade stabilizer and fades "
                       "the joint torque between them (thesis 4.3)", Ts, t, xs, u, p, ys, y, xd_next, P=P,
                       checks=checks)


def reference_step(t: float, xd, u, prm: dict, r_y: float, r0_y: float, Ts: float = W.TS):
    """(4.30)-(4.31) in numpy; ``r_y``, ``r0_y`` from the kinematics. Returns ``(y, xd_next)``."""
    n_sw, e_prev, has_prev = xd
    finished, q = u[0], u[1:10]
    tau_su, tau_cart = u[10:17], u[17:24]
    e = r_y - r0_y
    crossing = (has_prev > 0.5 and e_prev * e <= 0) or abs(e) <= prm["r_y_band"]
    ready = (finished >= 0.5 and crossing
             and abs(q[7]) < prm["q_switch_max"] and abs(q[8]) < prm["q_switch_max"])
    forced = prm["t_force"] >= 0 and t >= prm["t_force"] - Ts / 2
    if n_sw > -0.5:
        n = n_sw
    else:
        n = 0.0 if (ready or forced) else -1.0
    w = min(n * Ts / prm["T_f"], 1.0) if n >= 0 else 0.0
    tau = w * tau_cart + (1 - w) * tau_su
    enable = 1.0 if n_sw > 0.5 else 0.0
    phase = 0.0 if n < 0 else (1.0 if w < 1 else 2.0)
    return np.r_[tau, enable, phase, w], np.array([n + 1 if n >= 0 else -1.0, e, 1.0])
