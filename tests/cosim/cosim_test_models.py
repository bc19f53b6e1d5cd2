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


def feedback_scenario(k: float, *, a: float | None = None, x0: float = 1.0, stop: float = 0.5,
                      name: str | None = None,
                      description: str | None = "integrator with proportional feedback",
                      fmu_dir: str = "@FMU_DIR@", coupling: str | None = None,
                      step_size: float | None = None, record=("plant.x", "ctrl.y"),
                      interval: int | None = None) -> str:
    """Scenario TOML of the tests' closed loop: ``Integrator`` (x' = a x + u) fed back through
    ``Gain`` (u = k x), so x(t) = x0 exp((a + k) t). ``@FMU_DIR@`` is replaced by the
    ``scenario_file`` fixture; optional keys are left out when None."""
    head = [f'name = "{name}"'] if name is not None else []
    head += [f'description = "{description}"'] if description else []
    head.append(f"stop_time = {stop}")
    head += [f"step_size = {step_size}"] if step_size is not None else []
    head += [f'coupling = "{coupling}"'] if coupling is not None else []
    plant = f"x0 = {x0}" + ("" if a is None else f", a = {a}")
    lines = head + [
        f'fmu_dir = "{fmu_dir}"',
        "[fmus.plant]", 'file = "Integrator.fmu"', f"parameters = {{ {plant} }}",
        "[fmus.ctrl]", 'file = "Gain.fmu"', f"parameters = {{ k = {k} }}",
        "[[connections]]", 'from = "plant.x"', 'to = "ctrl.u"',
        "[[connections]]", 'from = "ctrl.y"', 'to = "plant.u"',
        "[record]", "variables = [" + ", ".join(f'"{r}"' for r in record) + "]",
    ]
    lines += [f"interval = {interval}"] if interval is not None else []
    return "\n" + "\n".join(lines) + "\n"
