"""What a model hands to the FMU builder: symbolic expressions plus variable metadata.

A plant is a :class:`ContinuousDefinition` (ODE ``xdot = f(x, u, p)``, outputs
``y = h(x, u, p)``, initial state ``x0(p)``). Every FMU variable name follows the
structured naming convention of DESIGN.md section 3 (``q[1]``, ``com[3,2]``...).
Nothing FMI-specific lives here; :mod:`fmu_build.fmu` turns a definition into C and XML.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca

# The smallest positive double: ``min=POSITIVE`` is the inclusive FMI form of "> 0", exactly.
POSITIVE = math.ulp(0.0)


@dataclass(frozen=True)
class Var:
    """One scalar FMU variable.

    ``min`` / ``max``: inclusive bounds (FMI semantics) of a parameter, written to
    modelDescription.xml; :func:`bound_checks` turns them into the FMU's runtime checks, so the
    declared range and the check cannot disagree.
    """

    name: str
    unit: str = ""
    description: str = ""
    start: float | None = None
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class Check:
    """A validity condition on parameters, checked at fmi2ExitInitializationMode.

    The condition holds when ``expr > 0``; otherwise the FMU returns fmi2Error and logs
    ``message`` together with the offending value of ``expr``.
    """

    expr: ca.SX
    message: str


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else repr(float(x))


def bound_message(v: Var) -> str:
    """What the FMU logs when a parameter is outside [min, max]; the logged value is the signed
    distance to the violated bound (the parameter itself for the bounds 0 and POSITIVE)."""
    if v.min is not None and v.max is not None:
        return f"{v.name} must be between {_num(v.min)} and {_num(v.max)}"
    if v.min == POSITIVE:
        return f"{v.name} must be positive"
    if v.min == 0.0:
        return f"{v.name} must not be negative"
    return f"{v.name} must be >= {_num(v.min)}" if v.min is not None else f"{v.name} must be <= {_num(v.max)}"


def bound_checks(p: ca.SX, parameters: list[Var]) -> list[Check]:
    """The checks ``min <= p_i <= max`` of every bounded parameter, exact at the bound: the
    condition ``(p - min) + (p >= min) > 0`` holds exactly when p >= min (and ``p > 0`` is
    ``p >= POSITIVE``), without tolerances such as ``p + 1e-300``."""
    out = []
    for i, v in enumerate(parameters):
        s = p[i]
        if v.min == POSITIVE:
            out.append(Check(s, bound_message(v)))
        elif v.min is not None:
            out.append(Check((s - v.min) + (s >= v.min), bound_message(v)))
        if v.max is not None:
            out.append(Check((v.max - s) + (s <= v.max), bound_message(v)))
    return out


def _with_bound_checks(p: ca.SX, parameters: list[Var], checks: list[Check]) -> list[Check]:
    have = {c.message for c in checks}
    return [c for c in bound_checks(p, parameters) if c.message not in have] + list(checks)


def _check_bounds(name: str, parameters: list[Var]) -> None:
    for v in parameters:
        lo = -math.inf if v.min is None else v.min
        hi = math.inf if v.max is None else v.max
        if lo > hi or (v.start is not None and not lo <= v.start <= hi):
            raise ValueError(f"{name}: parameter {v.name} has start {v.start!r} outside [min, max] = "
                             f"[{v.min!r}, {v.max!r}]")


@dataclass
class ContinuousDefinition:
    """A continuous-time model: the plant FMUs (Model Exchange + Co-Simulation).

    - ``x``, ``u``, ``p``: column SX symbols of the states, inputs and parameters;
    - ``xdot``: SX expression of the state derivative, same length as ``x``;
    - ``y``: SX expression of the non-state outputs (may be empty);
    - ``x0``: SX expression of the initial state in terms of ``p`` only;
    - ``states`` / ``inputs`` / ``outputs`` / ``parameters``: metadata, one ``Var`` per
      entry of ``x`` / ``u`` / ``y`` / ``p`` in the same order; parameter ``start`` values
      are the defaults written into modelDescription.xml;
    - ``state_is_output``: states that are also FMU outputs (for example ``q[1]``);
    - ``checks``: parameter validity conditions (the bounds of ``parameters`` are added);
    - ``h_int``: default internal step of the Co-Simulation RK4 integrator (an FMU parameter);
    - ``jacobian``: optional exact ``d(xdot; y) / d(x; u)``, (nx + ny) x (nx + nu), cheaper to
      evaluate than CasADi's automatic one (which is used when it is None); the FMU computes it
      once per state and answers fmi2GetDirectionalDerivative from it.
    """

    name: str
    description: str
    x: ca.SX
    u: ca.SX
    p: ca.SX
    xdot: ca.SX
    y: ca.SX
    x0: ca.SX
    states: list[Var]
    inputs: list[Var]
    outputs: list[Var]
    parameters: list[Var]
    state_is_output: list[bool] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)
    h_int: float = 1e-4
    jacobian: ca.SX | None = None

    def __post_init__(self) -> None:
        sizes = {
            "states": (len(self.states), self.x.numel()),
            "xdot": (self.xdot.numel(), self.x.numel()),
            "x0": (self.x0.numel(), self.x.numel()),
            "inputs": (len(self.inputs), self.u.numel()),
            "outputs": (len(self.outputs), self.y.numel()),
            "parameters": (len(self.parameters), self.p.numel()),
        }
        for what, (have, want) in sizes.items():
            if have != want:
                raise ValueError(f"{self.name}: {what} has {have} entries, expected {want}")
        if self.jacobian is not None and self.jacobian.shape != (
                self.x.numel() + self.y.numel(), self.x.numel() + self.u.numel()):
            raise ValueError(f"{self.name}: jacobian is {self.jacobian.shape}, expected "
                             f"{(self.x.numel() + self.y.numel(), self.x.numel() + self.u.numel())}")
        if not self.state_is_output:
            self.state_is_output = [False] * len(self.states)
        if len(self.state_is_output) != len(self.states):
            raise ValueError(f"{self.name}: state_is_output must have one entry per state")
        names = [v.name for v in self.states + self.inputs + self.outputs + self.parameters]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"{self.name}: duplicate variable names {dupes}")
        _check_bounds(self.name, self.parameters)
        self.checks = _with_bound_checks(self.p, self.parameters, self.checks)


@dataclass
class DiscreteDefinition:
    """A sampled-data model: the controller FMUs (Co-Simulation only).

    At every sample instant ``t_k = k * Ts`` inside ``fmi2DoStep`` the state is updated,
    ``xd <- xd_next(xd, u, p, t_k[, d])``, with the inputs held; the outputs
    ``y(xd, u, p, t[, d])`` are evaluated whenever they are read (direct feedthrough from
    ``u``). ``Ts`` is an FMU parameter with default ``sample_time``.

    - ``xd``, ``u``, ``p``: column SX symbols; ``t``: scalar SX symbol of time;
    - ``xd0``: initial state in terms of ``p`` only;
    - ``data`` / ``data_values``: optional large constant table (e.g. gain matrices), shipped
      in the FMU's ``resources/`` and read at instantiation. With ``data_row = 0`` the
      functions see the whole table (``data`` has ``data_values.size`` entries); with
      ``data_row = n`` the table is rows of ``n`` values and the functions see row
      ``k = round(t / Ts)`` (clamped to the last row), so ``data`` has ``n`` entries.
    """

    name: str
    description: str
    xd: ca.SX
    u: ca.SX
    p: ca.SX
    t: ca.SX
    y: ca.SX
    xd_next: ca.SX
    xd0: ca.SX
    states: list[Var]
    inputs: list[Var]
    outputs: list[Var]
    parameters: list[Var]
    checks: list[Check] = field(default_factory=list)
    sample_time: float = 1e-3
    data: ca.SX | None = None
    data_values: object = None  # numpy array, flattened row-major when written
    data_row: int = 0

    def __post_init__(self) -> None:
        sizes = {
            "states": (len(self.states), self.xd.numel()),
            "xd_next": (self.xd_next.numel(), self.xd.numel()),
            "xd0": (self.xd0.numel(), self.xd.numel()),
            "inputs": (len(self.inputs), self.u.numel()),
            "outputs": (len(self.outputs), self.y.numel()),
            "parameters": (len(self.parameters), self.p.numel()),
            "t": (self.t.numel(), 1),
        }
        for what, (have, want) in sizes.items():
            if have != want:
                raise ValueError(f"{self.name}: {what} has {have} entries, expected {want}")
        if (self.data is None) != (self.data_values is None):
            raise ValueError(f"{self.name}: data and data_values go together")
        names = [v.name for v in self.states + self.inputs + self.outputs + self.parameters]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"{self.name}: duplicate variable names {dupes}")
        _check_bounds(self.name, self.parameters)
        self.checks = _with_bound_checks(self.p, self.parameters, self.checks)
