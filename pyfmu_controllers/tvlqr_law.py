"""The swing-up TVLQR control law (4.8) as a discrete law, and its numpy reference.

At t_k the FMU reads row k of its data table (``resources/``): ``w_k = [x_d^k (18), u_d^k (7),
K^k (7 x 18, row-major)]`` with ``k = clamp(round(t_k / Ts), 0, N - 1)`` (:func:`table_index`;
after the last node the last row, i.e. the stationary gain (4.4) at the end posture, stays
active). The law

    u_lqr = K^k (x - x_d^k)                                  (4.8b)
    tau   = u_d^k + u_lqr - c_g g_r(q)                       (4.8a), 6.1.2

with ``x = [q; qd]`` the measured state and ``c_g`` = ``robot_gravity_compensated`` (1 in the
experiment: the robot controller adds the robot's gravity torque g_r itself, 6.1.2; g_r is the
gravity vector of robot bodies 1..7 alone, evaluated at the measured q). ``finished`` is 1 from
``t >= t1`` on (end of the swing-up, the signal of 4.3 to the supervisor).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from sip_physics import system
from sip_physics.parameters import ParameterSet, Params, load_parameter_set

from fmu_build.checks import nonnegative
from fmu_build.contract import Component, Signals, Table

from .laws import ANGLE, RATE, sampled_law
from .weights import TS

N_Q = 9
N_X = 18
N_U = 7
N_TABLE = N_X + N_U + N_U * N_X


def table_index(t: float, N: int, Ts: float = TS) -> int:
    """Row of the data table active at time t: nearest node, clamped to [0, N-1]."""
    return int(min(max(np.floor(t / Ts + 0.5), 0), N - 1))


def robot_gravity(q, P: Params):
    """g_r(q_r): gravity torques of robot bodies 1..7 alone (pendulum bodies 8, 9 removed)."""
    from dataclasses import replace

    m = list(P.m)
    m[7] = 0.0
    m[8] = 0.0
    Pr = replace(P, m=m)
    q9 = ca.vertcat(*[q[i] for i in range(N_Q)])
    return system.bias_forces(q9, ca.SX.zeros(N_Q), None, Pr)[:N_U]


def tvlqr_law(pset: ParameterSet | None = None, t1: float = 2.0, Ts: float = TS,
              robot_gravity_compensated: bool = False) -> Component:
    """The TVLQR law; ``t1`` is the default of the end time of the swing-up trajectory."""
    pset = pset or load_parameter_set()
    u = Signals("input")
    q = u.vector("q_meas", N_Q, "rad", "measured angle of joint", labels=ANGLE)
    qd = u.vector("qd_meas", N_Q, "rad/s", "measured velocity of joint", labels=RATE)
    w = Signals("table")
    x_d = ca.vertcat(w.vector("q_d", N_Q, "rad", "desired angle (swing-up trajectory, 3.3) of joint", labels=ANGLE),
                     w.vector("qd_d", N_Q, "rad/s", "desired velocity (swing-up trajectory, 3.3) of joint",
                              labels=RATE))
    u_d = w.vector("tau_d", N_U, "N.m", "desired torque u_d,su (swing-up trajectory, 3.3) of joint")
    K = w.matrix("K", N_U, N_X, "", "TVLQR gain K_su (4.2b)")
    p = Signals("parameter")
    t1_ = p.scalar("t1", "s", "end time of the swing-up trajectory (finished = t >= t1)", t1, "trajectory")
    cg = p.flag("robot_gravity_compensated", "true: subtract the robot gravity g_r (the robot controller "
                "adds it, 6.1.2); false: full torque (simulation)", robot_gravity_compensated, "6.1.2")
    P = p.add_model_parameters(pset)
    t = ca.SX.sym("t")

    x = ca.vertcat(q, qd)
    u_lqr = K @ (x - x_d)
    tau = u_d + u_lqr - cg * robot_gravity(q, P)
    finished = ca.if_else(t >= t1_ - Ts / 2, 1, 0)
    y = ca.vertcat(tau, u_lqr, finished)
    ys = Signals("output")
    ys.vector("tau", N_U, "N.m", "joint torque u_su of the TVLQR (4.8a), joint")
    ys.vector("u_lqr", N_U, "N.m", "feedback part u_LQR,su = K (x - x_d) of the torque (4.8b), joint")
    ys.flag("finished", "true once the swing-up trajectory is over (t >= t1), signal to the supervisor (4.3)")
    return sampled_law("TVLQR", "Time-variant LQR along the swing-up trajectory (thesis 4.1, 4.8)", Ts, t,
                       Signals("state"), u, p, ys, y, ca.SX(0, 1), P=P, checks=[nonnegative(t1_, "t1")],
                       table=Table(w.sym, w.vars, per_sample=True),
                       notes=["table row k = clamp(round(t / Ts), 0, N-1): [q_d, qd_d, tau_d, K row-major]"])


def table_column_names() -> list[str]:
    """Column names of :meth:`TVLQRDesign.table`."""
    return ([f"q_d[{i}]" for i in range(1, 10)] + [f"qd_d[{i}]" for i in range(1, 10)]
            + [f"tau_d[{i}]" for i in range(1, 8)]
            + [f"K[{i},{j}]" for i in range(1, 8) for j in range(1, 19)])


# --- numpy reference -----------------------------------------------------------------------------


def reference_step(t: float, x: np.ndarray, row: np.ndarray, t1: float, robot_gravity_compensated: float,
                   g_r=None, Ts: float = TS):
    """(4.8) in numpy: returns ``(tau, u_lqr, finished)``; ``g_r(q)`` a numeric callable."""
    x_d = row[:N_X]
    u_d = row[N_X:N_X + N_U]
    K = row[N_X + N_U:].reshape(N_U, N_X)
    u_lqr = K @ (np.asarray(x) - x_d)
    tau = u_d + u_lqr
    if robot_gravity_compensated:
        tau = tau - robot_gravity_compensated * g_r(np.asarray(x)[:N_Q])
    finished = 1.0 if t >= t1 - Ts / 2 else 0.0
    return tau, u_lqr, finished
