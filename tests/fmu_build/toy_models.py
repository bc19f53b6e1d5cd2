"""Toy definitions for the FMU runtime tests, with independent reference solutions."""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from fmu_build.contract import Check, Component, Table, Var

# m[1], m[2], k[1], k[2], k3, c, x0[1], x0[2], v0[1], v0[2]
TOY_P = np.array([1.5, 0.7, 40.0, 25.0, 300.0, 0.8, 0.05, -0.02, 0.0, 0.3])


def two_mass_chain(name: str = "toy_chain") -> Component:
    """Wall - hardening spring k[1] (+ k3 x^3) - m[1] - spring k[2] / damper c - m[2] <- force F.

    Outputs: the acceleration of m[2] (direct feedthrough of F) and the force in spring 2;
    the two positions are states that are also outputs.
    """
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 1)
    p = ca.SX.sym("p", 10)
    x1, x2, v1, v2 = x[0], x[1], x[2], x[3]
    m1, m2, k1, k2, k3, c = p[0], p[1], p[2], p[3], p[4], p[5]
    f12 = k2 * (x2 - x1) + c * (v2 - v1)
    a1 = (-k1 * x1 - k3 * x1**3 + f12) / m1
    a2 = (u[0] - f12) / m2
    m = Var
    return Component(
        kind="continuous",
        name=name,
        description="Two masses on springs, a toy plant for the runtime tests",
        x=x,
        u=u,
        p=p,
        xdot=ca.vertcat(v1, v2, a1, a2),
        y=ca.vertcat(a2, k2 * (x2 - x1)),
        x0=p[6:10],
        states=[
            m("x[1]", "m", "Position of mass 1"),
            m("x[2]", "m", "Position of mass 2"),
            m("v[1]", "m/s", "Velocity of mass 1"),
            m("v[2]", "m/s", "Velocity of mass 2"),
        ],
        inputs=[m("F", "N", "Force on mass 2", start=0.0)],
        outputs=[m("a[2]", "m/s2", "Acceleration of mass 2"), m("f_spring", "N", "Force in spring 2")],
        parameters=[
            m("m[1]", "kg", "Mass 1", start=TOY_P[0]),
            m("m[2]", "kg", "Mass 2", start=TOY_P[1]),
            m("k[1]", "N/m", "Linear stiffness of spring 1", start=TOY_P[2]),
            m("k[2]", "N/m", "Stiffness of spring 2", start=TOY_P[3]),
            m("k3", "N/m3", "Cubic stiffness of spring 1", start=TOY_P[4]),
            m("c", "N.s/m", "Damping between the masses", start=TOY_P[5]),
            m("x0[1]", "m", "Initial position of mass 1", start=TOY_P[6]),
            m("x0[2]", "m", "Initial position of mass 2", start=TOY_P[7]),
            m("v0[1]", "m/s", "Initial velocity of mass 1", start=TOY_P[8]),
            m("v0[2]", "m/s", "Initial velocity of mass 2", start=TOY_P[9]),
        ],
        state_is_output=[True, True, False, False],
        checks=[
            Check(p[0], "mass m[1] must be positive"),
            Check(p[1], "mass m[2] must be positive"),
            Check(p[2], "stiffness k[1] must be positive"),
        ],
    )


def reference(p: np.ndarray, force: float, t_end: float, t_eval: np.ndarray) -> np.ndarray:
    """Tight scipy solution of the same ODE, written out independently of CasADi."""
    m1, m2, k1, k2, k3, c = p[:6]

    def rhs(_t, s):
        x1, x2, v1, v2 = s
        f12 = k2 * (x2 - x1) + c * (v2 - v1)
        return [v1, v2, (-k1 * x1 - k3 * x1**3 + f12) / m1, (force - f12) / m2]

    sol = solve_ivp(rhs, (0.0, t_end), p[6:10], method="DOP853", rtol=1e-12, atol=1e-14,
                    t_eval=t_eval)
    assert sol.success
    return sol.y.T


def scheduled_pi(name: str = "toy_pi", rows: int = 2001):
    """A PI controller whose proportional gain and offset come from a table, one row per
    sample: y = kp[k] e + xd + off[k], xd+ = xd + ki e."""
    xd = ca.SX.sym("xd", 1)
    u = ca.SX.sym("u", 1)
    p = ca.SX.sym("p", 2)
    t = ca.SX.sym("t")
    d = ca.SX.sym("d", 2)
    table = scheduled_pi_table(rows)
    return Component(
        kind="sampled",
        name=name,
        description="Gain-scheduled PI controller, a toy for the runtime tests",
        x=xd, u=u, p=p, t=t, Ts=1e-3,
        y=d[0] * u[0] + xd[0] + d[1],
        x_next=xd + p[0] * u[0],
        x0=p[1:2],
        states=[Var("xi", "N", "Integrator state")],
        inputs=[Var("e", "m", "Control error", start=0.0)],
        outputs=[Var("F_d", "N", "Commanded force")],
        parameters=[Var("ki", "N/m", "Integral gain per sample", start=0.002),
                    Var("xi0", "N", "Initial integrator state", start=0.1)],
        checks=[Check(p[0], "integral gain ki must be positive")],
        table=Table(d, values=table, per_sample=True),
    )


def scheduled_pi_table(rows: int = 2001) -> np.ndarray:
    k = np.arange(rows)
    return np.column_stack([1.0 + 1e-3 * k, 0.01 * k])
