"""Small FMUs for the master tests, built with the project's FMU builder.

- ``Integrator``: x' = a x + b u, output x (no direct feedthrough);
- ``Gain``: y = k u + c (direct feedthrough of u), no states;
- ``Oscillator``: x'' = -w^2 x - 2 z w x' + u, outputs x, v (no feedthrough) and
  y = x + d u (feedthrough).
"""

from __future__ import annotations

import casadi as ca

from fmu_build.contract import Check, Component, Var

EMPTY = ca.SX(0, 1)


def integrator(name: str = "Integrator") -> Component:
    x, u, p = ca.SX.sym("x", 1), ca.SX.sym("u", 1), ca.SX.sym("p", 3)
    return Component(
        kind="continuous",
        name=name, description="x' = a x + b u",
        x=x, u=u, p=p, xdot=p[0] * x[0] + p[1] * u[0], y=EMPTY, x0=p[2:3],
        states=[Var("x", "m", "state")],
        inputs=[Var("u", "m/s", "input", start=0.0)],
        outputs=[],
        parameters=[Var("a", "1/s", "pole", start=0.0), Var("b", "1", "input gain", start=1.0),
                    Var("x0", "m", "initial state", start=1.0)],
        state_is_output=[True],
        checks=[Check(p[1] * p[1], "input gain b must not be zero")],
    )


def gain(name: str = "Gain") -> Component:
    u, p = ca.SX.sym("u", 1), ca.SX.sym("p", 2)
    return Component(
        kind="continuous",
        name=name, description="y = k u + c",
        x=ca.SX.sym("x", 0), u=u, p=p, xdot=EMPTY, y=p[0] * u[0] + p[1], x0=EMPTY,
        states=[], inputs=[Var("u", "m", "input", start=0.0)],
        outputs=[Var("y", "m/s", "output")],
        parameters=[Var("k", "1/s", "gain", start=1.0), Var("c", "m/s", "offset", start=0.0)],
    )


def oscillator(name: str = "Oscillator") -> Component:
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 5)
    w, z, d = p[0], p[1], p[2]
    return Component(
        kind="continuous",
        name=name, description="damped oscillator",
        x=x, u=u, p=p, xdot=ca.vertcat(x[1], -w * w * x[0] - 2 * z * w * x[1] + u[0]),
        y=x[0] + d * u[0], x0=p[3:5],
        states=[Var("x", "m", "position"), Var("v", "m/s", "velocity")],
        inputs=[Var("u", "m/s2", "force per mass", start=0.0)],
        outputs=[Var("y", "m", "position plus feedthrough")],
        parameters=[Var("w", "rad/s", "natural frequency", start=6.0),
                    Var("zeta", "1", "damping ratio", start=0.1),
                    Var("d", "s2", "feedthrough", start=0.0),
                    Var("x0", "m", "initial position", start=0.2),
                    Var("v0", "m/s", "initial velocity", start=0.0)],
        state_is_output=[True, True],
    )
