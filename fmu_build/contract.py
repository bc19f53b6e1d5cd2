"""The component contract: what a plant or a controller declares, and what the builder,
the runtime and the master derive from it.

A :class:`Component` is symbolic CasADi expressions plus one :class:`Var` per input, output,
state and parameter (name, unit, description, start, min/max, type, variability), its kind
(``"continuous"``: an ODE plant, Model Exchange + Co-Simulation; ``"sampled"``: a controller
updated every ``Ts``, Co-Simulation only), its optional data :class:`Table` and its
:mod:`checks <fmu_build.checks>` (ranges, positive definiteness, general conditions, each with
its message). Nothing FMI-specific is decided here except the one compiled
:func:`variable_table` (value reference, kind, index, name, type, causality, variability,
...), from which the FMI 2 and FMI 3 modelDescription.xml, the C table ``rt_variables`` of
``model.c`` and the dependency structure (the master's feedthrough metadata) are all rendered.

Continuous (``kind="continuous"``): ``xdot = f(x, u, p)``, ``y = h(x, u, p)``, ``x(0) = x0(p)``.
Sampled (``kind="sampled"``): at ``t_k = k Ts``

    y_k       = h(t_k, x_k, u_k, p, w_k)      (outputs, read at t_k)
    x_{k+1}   = f(t_k, x_k, u_k, p, w_k)      (``x_next``: the state after t_k -> t_k + Ts)

with ``x_0 = x0(p)`` and ``w`` the data table (one row per sample, or the whole table).

Variable names follow the structured naming convention of DESIGN.md 3 (``q[1]``, ``K[2,5]``).
:class:`Signals` is the one way to declare variables together with their symbols.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from sip_physics.parameters import parameter_layout, symbolic, validity_conditions

from .units import derivative_unit
from .checks import (POSITIVE, Check, PositiveDefinite, Range, bounded, conditions, nonnegative,
                     positive, unit_interval)

__all__ = ["BOOLEAN", "INTEGER", "POSITIVE", "REAL", "Check", "Component", "PositiveDefinite",
           "Range", "Signals", "Table", "Var", "VariableRow", "bounded", "nonnegative", "positive",
           "select_parameters", "unit_interval", "variable_table", "vector_vars"]

REAL, INTEGER, BOOLEAN = "Real", "Integer", "Boolean"
TYPES = (REAL, INTEGER, BOOLEAN)
CONTINUOUS, SAMPLED = "continuous", "sampled"


@dataclass(frozen=True)
class Var:
    """One scalar FMU variable.

    ``min`` / ``max``: inclusive bounds (FMI semantics), written to modelDescription.xml; for a
    parameter the component also checks them at initialization (:class:`fmu_build.checks.Range`),
    so the declared range and the check cannot disagree. ``type``: Real, Integer (counts,
    indices) or Boolean (on/off switches; CasADi sees 0.0 / 1.0). ``variability``: None for
    the default of its role (see :func:`variable_table`).
    """

    name: str
    unit: str = ""
    description: str = ""
    start: float | None = None
    min: float | None = None
    max: float | None = None
    type: str = REAL
    variability: str | None = None

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f"variable {self.name}: type {self.type!r} is not one of {TYPES}")
        if self.type == BOOLEAN:
            if self.unit or self.min is not None or self.max is not None:
                raise ValueError(f"Boolean variable {self.name} has no unit, min or max")
            if self.start is not None and self.start not in (0.0, 1.0):
                raise ValueError(f"Boolean variable {self.name}: start {self.start!r} is not 0 or 1")
        if self.type == INTEGER and self.start is not None and float(self.start) != int(self.start):
            raise ValueError(f"Integer variable {self.name}: start {self.start!r} is not an integer")


def vector_vars(prefix: str, idx, unit: str, description: str, start=None, *, type: str = REAL,
                labels: dict[int, str] | None = None, **bounds) -> list[Var]:
    """``prefix[i]`` for i in ``idx``, described as ``"<description> <i>"`` (and
    ``" (<labels[i]>)"`` where given, e.g. the pendulum angles); ``start`` a scalar or a
    sequence over ``idx``."""
    idx = list(idx)
    starts = [None] * len(idx) if start is None else list(np.broadcast_to(np.asarray(start, float), (len(idx),)))
    labels = labels or {}
    return [Var(f"{prefix}[{i}]", unit, f"{description} {i}" + (f" ({labels[i]})" if i in labels else ""),
                None if s is None else float(s), type=type, **bounds)
            for i, s in zip(idx, starts)]


class Signals:
    """Builder for a named, documented column of scalar SX symbols (inputs, states, ...)."""

    def __init__(self, kind: str):
        self.kind = kind
        self._syms: list[ca.SX] = []
        self.vars: list[Var] = []
        self.sources: dict[str, str] = {}

    def add(self, sym: ca.SX, var: Var, source: str = "") -> ca.SX:
        self._syms.append(sym)
        self.vars.append(var)
        if source:
            self.sources[var.name] = source
        return sym

    def scalar(self, name: str, unit: str, description: str, start: float | None = None,
               source: str = "", *, type: str = REAL, **bounds) -> ca.SX:
        return self.add(ca.SX.sym(name), Var(name, unit, description, None if start is None else float(start),
                                             type=type, **bounds), source)

    def flag(self, name: str, description: str, start: float | None = None, source: str = "") -> ca.SX:
        """An on/off switch (Boolean; CasADi sees 0.0 or 1.0)."""
        return self.scalar(name, "", description, None if start is None else float(bool(start)), source,
                           type=BOOLEAN)

    def vector(self, name: str, n: int, unit: str, description: str, start=None, source: str = "",
               first: int = 1, *, type: str = REAL, labels: dict[int, str] | None = None, **bounds) -> ca.SX:
        """``name[first]`` .. ``name[first + n - 1]``; ``start`` is a scalar or a sequence."""
        out = [self.add(ca.SX.sym(v.name), v, source)
               for v in vector_vars(name, range(first, first + n), unit, description, start, type=type,
                                    labels=labels, **bounds)]
        return ca.vertcat(*out) if out else ca.SX(0, 1)

    def matrix(self, name: str, rows: int, cols: int, unit: str, description: str, start=None,
               source: str = "") -> ca.SX:
        """``name[i,j]`` in row-major order; returns the rows x cols SX matrix."""
        start_m = None if start is None else np.broadcast_to(np.asarray(start, float), (rows, cols))
        M = ca.SX(rows, cols)
        for i in range(rows):
            for j in range(cols):
                M[i, j] = self.scalar(f"{name}[{i + 1},{j + 1}]", unit, f"{description} ({i + 1},{j + 1})",
                                      None if start_m is None else start_m[i, j], source)
        return M

    def add_model_parameters(self, pset, description_prefix: str = "controller model: "):
        """All physical parameters of :func:`parameter_layout` (unused ones are pruned by
        :func:`select_parameters`); returns the :class:`Params` view of the new symbols."""
        p, P = symbolic()
        for k, v in enumerate(model_parameter_vars(pset, description_prefix)):
            self.add(p[k], v, f"model parameter (parameter set '{pset.name}')")
        return P

    @property
    def sym(self) -> ca.SX:
        return ca.vertcat(*self._syms) if self._syms else ca.SX(0, 1)

    def starts(self) -> np.ndarray:
        return np.array([np.nan if v.start is None else v.start for v in self.vars], dtype=float)


def model_parameter_vars(pset, description_prefix: str = "") -> list[Var]:
    """The physical parameters (names, units, descriptions of :func:`parameter_layout`) with
    the values of ``pset`` as starts and the ranges of :func:`validity_conditions` as min/max."""
    _, P = symbolic()
    bounds = _symbol_ranges(validity_conditions(P))
    return [Var(n, u, f"{description_prefix}{d}", float(v), **bounds.get(n, {}))
            for (n, u, d), v in zip(parameter_layout(), pset.flat())]


def _symbol_ranges(checks) -> dict[str, dict[str, float | None]]:
    """name -> {min, max} of the :class:`Range` checks directly on a parameter symbol."""
    return {c.name: {"min": c.lo, "max": c.hi} for c in checks
            if isinstance(c, Range) and isinstance(c.expr, ca.SX) and c.expr.is_symbolic()}


def select_parameters(p: Signals, exprs: list[ca.SX], *, model_checks=(), checks=(),
                      keep=None) -> tuple[ca.SX, list[Var], list[Check]]:
    """The one pruning routine: which parameters of ``p`` a component exposes, and its checks.

    Parameters declared by the component itself always stay. Of the physical (model)
    parameters, ``keep(name)`` decides when given (the plants: the equations must then not use
    a dropped one, else ValueError); otherwise those that ``exprs`` depend on stay (the
    controllers). ``checks``: the component's own checks; :class:`Range` checks on a symbol
    also set that parameter's min/max. ``model_checks``: :func:`validity_conditions` of the
    physics; those whose parameters are all kept are added, except the ranges on one symbol,
    already declared as min/max (and checked from there).
    """
    model_names = {name for name, _, _ in parameter_layout()}
    sym = p.sym
    ranges = _symbol_ranges(checks)
    variables = [replace(v, **ranges[v.name]) if v.name in ranges else v for v in p.vars]
    used = np.zeros(sym.numel(), dtype=bool)
    for e in exprs:
        if e.numel():
            used |= np.array(ca.which_depends(e, sym, 1, False), dtype=bool)
    is_model = [v.name in model_names for v in variables]
    kept = [not m or (keep(v.name) if keep else used[i]) for i, (v, m) in enumerate(zip(variables, is_model))]
    if keep is not None and any(used[i] and not kept[i] for i in range(len(kept))):
        bad = [variables[i].name for i in range(len(kept)) if used[i] and not kept[i]]
        raise ValueError(f"the equations use parameters that are not exposed: {bad}")
    own = [c for c in checks if not (isinstance(c, Range) and c.name in ranges)]
    extra = []
    for c in model_checks:
        if isinstance(c, Range) and isinstance(c.expr, ca.SX) and c.expr.is_symbolic():
            continue  # declared as the parameter's min/max
        exprs_c = [ca.SX(e) for e, _ in c.conditions()]
        dep = np.zeros(sym.numel(), dtype=bool)
        for e in exprs_c:
            dep |= np.array(ca.which_depends(e, sym, 1, False), dtype=bool)
        if dep.any() and all(kept[i] for i in np.flatnonzero(dep)):
            extra.append(c)
    idx = [i for i in range(len(variables)) if kept[i]]
    return ((ca.vertcat(*[sym[i] for i in idx]) if idx else ca.SX(0, 1)), [variables[i] for i in idx],
            own + extra)


@dataclass
class Table:
    """A constant data table shipped in the FMU's ``resources/`` and read at instantiation.

    ``sym``: the SX symbols the equations see; ``columns``: one :class:`Var` per symbol
    (documentation of the columns); ``values``: the numbers (set when the table is known, e.g.
    the TVLQR gains after the design); ``per_sample``: the table is rows of ``sym.numel()``
    values and the equations see row ``k = round(t / Ts)`` (clamped to the last row); else they
    see the whole table.
    """

    sym: ca.SX
    columns: list[Var] = field(default_factory=list)
    values: object = None
    per_sample: bool = True

    @property
    def row(self) -> int:
        """The runtime's ``data_row``: values per row (0: the whole table)."""
        return self.sym.numel() if self.per_sample else 0


def _column(e: ca.SX) -> ca.SX:
    return ca.reshape(e, e.numel(), 1)


@dataclass
class Component:
    """A plant (``kind="continuous"``) or controller (``kind="sampled"``) definition.

    - ``x``, ``u``, ``p``: column SX symbols of the states, inputs and parameters;
    - ``y``: outputs (may be empty); ``x0``: initial state in terms of ``p`` only;
    - continuous: ``xdot`` (same length as ``x``), ``h_int`` (default Co-Simulation RK4 step),
      ``state_is_output``, optional exact ``jacobian`` ``d(xdot; y)/d(x; u)``;
    - sampled: ``x_next``, the time symbol ``t``, the sample time ``Ts``, optional ``table``;
    - ``states`` / ``inputs`` / ``outputs`` / ``parameters``: one :class:`Var` per entry of
      ``x`` / ``u`` / ``y`` / ``p`` in the same order (parameter starts are the defaults);
    - ``checks``: parameter validity checks; the min/max of ``parameters`` become
      :class:`Range` checks automatically (:meth:`all_checks`);
    - ``sources``: provenance of parameter values (name -> source); ``notes``: documentation.
    """

    name: str
    description: str
    kind: str
    x: ca.SX
    u: ca.SX
    p: ca.SX
    y: ca.SX
    x0: ca.SX
    states: list[Var]
    inputs: list[Var]
    outputs: list[Var]
    parameters: list[Var]
    xdot: ca.SX | None = None
    x_next: ca.SX | None = None
    t: ca.SX | None = None
    Ts: float | None = None
    h_int: float = 1e-4
    table: Table | None = None
    state_is_output: list[bool] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)
    jacobian: ca.SX | None = None
    sources: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.kind not in (CONTINUOUS, SAMPLED):
            raise ValueError(f"{self.name}: kind must be {CONTINUOUS!r} or {SAMPLED!r}, got {self.kind!r}")
        nx = self.x.numel()
        sizes = {"states": (len(self.states), nx), "x0": (self.x0.numel(), nx),
                 "inputs": (len(self.inputs), self.u.numel()), "outputs": (len(self.outputs), self.y.numel()),
                 "parameters": (len(self.parameters), self.p.numel())}
        if self.continuous:
            if self.xdot is None:
                raise ValueError(f"{self.name}: a continuous component needs xdot")
            sizes["xdot"] = (self.xdot.numel(), nx)
            if not self.state_is_output:
                self.state_is_output = [False] * nx
            if len(self.state_is_output) != nx:
                raise ValueError(f"{self.name}: state_is_output must have one entry per state")
        else:
            if self.x_next is None or self.t is None or self.Ts is None:
                raise ValueError(f"{self.name}: a sampled component needs x_next, t and Ts")
            sizes["x_next"] = (self.x_next.numel(), nx)
            sizes["t"] = (self.t.numel(), 1)
            if self.table is not None and self.table.columns:
                sizes["table columns"] = (len(self.table.columns), self.table.sym.numel())
        for what, (have, want) in sizes.items():
            if have != want:
                raise ValueError(f"{self.name}: {what} has {have} entries, expected {want}")
        if self.jacobian is not None and self.jacobian.shape != (nx + self.y.numel(), nx + self.u.numel()):
            raise ValueError(f"{self.name}: jacobian is {self.jacobian.shape}, expected "
                             f"{(nx + self.y.numel(), nx + self.u.numel())}")
        names = [v.name for v in self.states + self.inputs + self.outputs + self.parameters]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"{self.name}: duplicate variable names {dupes}")
        for v in self.parameters:
            lo = -math.inf if v.min is None else v.min
            hi = math.inf if v.max is None else v.max
            if lo > hi or (v.start is not None and not lo <= v.start <= hi):
                raise ValueError(f"{self.name}: parameter {v.name} has start {v.start!r} outside [min, max] = "
                                 f"[{v.min!r}, {v.max!r}]")
        others = ca.vertcat(self.x, self.u, *([self.t] if self.t is not None else []),
                            *([self.table.sym] if self.table is not None else []))
        if ca.depends_on(_column(self.x0), others):
            raise ValueError(f"{self.name}: the initial state may depend on parameters only")
        for e, message in conditions(self.checks):
            if ca.depends_on(ca.SX(e), others):
                raise ValueError(f"{self.name}: check '{message}' may depend on parameters only")

    # --- what it is -------------------------------------------------------------------------------

    @property
    def continuous(self) -> bool:
        return self.kind == CONTINUOUS

    @property
    def step_name(self) -> str:
        """The name of the step parameter: ``h_int`` (RK4 step) or ``Ts`` (sample time)."""
        return "h_int" if self.continuous else "Ts"

    @property
    def step_default(self) -> float:
        return float(self.h_int if self.continuous else self.Ts)

    @property
    def w(self) -> ca.SX:
        """The data-table symbols the equations see (empty without a table)."""
        return self.table.sym if self.table is not None else ca.SX(0, 1)

    def all_checks(self) -> list[Check]:
        """The declared ranges of the parameters (not already a check) followed by ``checks``."""
        have = {c.message for c in self.checks}
        ranges = []
        for i, v in enumerate(self.parameters):
            if v.type != BOOLEAN and (v.min is not None or v.max is not None):
                r = Range(expr=self.p[i], name=v.name, lo=v.min, hi=v.max)
                if r.message not in have:
                    ranges.append(r)
        return ranges + list(self.checks)

    def conditions(self) -> list[tuple[ca.SX, str]]:
        """The ``(expr, message)`` pairs the FMU evaluates (holds when expr > 0)."""
        return [(ca.SX(e), m) for e, m in conditions(self.all_checks())]

    def variables(self, step: float | None = None) -> list[VariableRow]:
        """The compiled variable table (see :func:`variable_table`)."""
        return variable_table(self, step)

    # --- CasADi functions and numerics (tests, references) ----------------------------------------

    def function(self) -> ca.Function:
        """Continuous: ``f(x, u, p) -> (xdot, y)``; sampled: ``step(t, x, u, p, w) -> (y, x_next)``."""
        if self.continuous:
            return ca.Function(self.name, [self.x, self.u, self.p], [self.xdot, self.y],
                               ["x", "u", "p"], ["xdot", "y"])
        return ca.Function(self.name, [self.t, self.x, self.u, self.p, self.w], [self.y, self.x_next],
                           ["t", "xd", "u", "p", "w"], ["y", "xd_next"])

    def initial_state_function(self) -> ca.Function:
        return ca.Function(f"{self.name}_x0", [self.p], [self.x0], ["p"], ["xd0"])

    def defaults(self) -> np.ndarray:
        """Parameter start values (the FMU's defaults)."""
        return np.array([v.start for v in self.parameters], dtype=float)

    def parameter_values(self, **overrides) -> np.ndarray:
        """Defaults with entries replaced by name: ``parameter_values(**{"K0[1]": 400})``, or a
        whole vector by its base name: ``parameter_values(K0=np.full(6, 400))``."""
        p = self.defaults()
        index = {v.name: i for i, v in enumerate(self.parameters)}
        for key, value in overrides.items():
            if key in index:
                p[index[key]] = float(value)
                continue
            members = [i for i, v in enumerate(self.parameters) if v.name.split("[")[0] == key]
            if not members:
                raise KeyError(f"{self.name}: no parameter named {key!r}")
            value = np.asarray(value, float).ravel()
            if value.size != len(members):
                raise ValueError(f"{self.name}: parameter {key!r} has {len(members)} entries, got {value.size}")
            p[members] = value
        return p

    def index(self, kind: str, name: str) -> int:
        """Position of variable ``name`` in ``states``/``inputs``/``outputs``/``parameters``."""
        seq = {"states": self.states, "inputs": self.inputs, "outputs": self.outputs,
               "parameters": self.parameters,
               "table_columns": self.table.columns if self.table else []}[kind]
        for i, v in enumerate(seq):
            if v.name == name:
                return i
        raise KeyError(f"{self.name}: no {kind[:-1]} named {name!r}")

    def check_parameters(self, p=None) -> None:
        """Raise ``ValueError`` with the message of the first violated check (as the FMU would
        return fmi2Error at initialization)."""
        p = self.defaults() if p is None else np.asarray(p, float)
        if not np.all(np.isfinite(p)):
            bad = self.parameters[int(np.flatnonzero(~np.isfinite(p))[0])].name
            raise ValueError(f"{self.name}: parameter {bad} is not finite")
        for v, x in zip(self.parameters, p):  # what the FMU's typed setters refuse
            if v.type == BOOLEAN and x not in (0.0, 1.0):
                raise ValueError(f"{self.name}: Boolean parameter {v.name} = {x!r} is neither 0 (false) nor 1 (true)")
            if v.type == INTEGER and x != int(x):
                raise ValueError(f"{self.name}: Integer parameter {v.name} = {x!r} is not an integer")
        for e, message in self.conditions():
            value = float(ca.Function("check", [self.p], [e])(p))
            if not value > 0:
                raise ValueError(f"{self.name}: {message} (value = {value:.6g})")

    def output_dependencies(self) -> dict[str, list[str]]:
        """Direct feedthrough: output name -> names of the inputs it depends on at the same
        instant (structural, from CasADi's sparsity; what the master orders the graph by)."""
        out = {}
        for i, v in enumerate(self.outputs):
            dep = ca.which_depends(self.y[i], self.u, 1, False) if self.u.numel() else []
            out[v.name] = [self.inputs[j].name for j, d in enumerate(dep) if d]
        return out

    def step(self, t: float, xd, u, p=None, w=None, fn: ca.Function | None = None):
        """Sampled: one step evaluated numerically, ``(y, x_next)`` as 1-D arrays."""
        if self.continuous:
            raise TypeError(f"{self.name} is continuous: use derivatives()")
        fn = fn or self.function()
        p = self.defaults() if p is None else p
        w = np.zeros(self.w.numel()) if w is None else w
        y, xn = fn(t, np.asarray(xd, float), np.asarray(u, float), np.asarray(p, float), np.asarray(w, float))
        return np.array(y).ravel(), np.array(xn).ravel()

    def derivatives(self, x, u, p=None, fn: ca.Function | None = None):
        """Continuous: ``(xdot, y)`` evaluated numerically as 1-D arrays."""
        if not self.continuous:
            raise TypeError(f"{self.name} is sampled: use step()")
        fn = fn or self.function()
        p = self.defaults() if p is None else p
        xdot, y = fn(np.asarray(x, float), np.asarray(u, float), np.asarray(p, float))
        return np.array(xdot).ravel(), np.array(y).ravel()

    def initial_state(self, p=None) -> np.ndarray:
        p = self.defaults() if p is None else p
        return np.array(self.initial_state_function()(p)).ravel()

    def with_inputs(self, starts: dict[str, float]) -> Component:
        """A copy whose inputs start at ``starts`` (what an unconnected input reads)."""
        inputs = [replace(v, start=float(starts[v.name])) if v.name in starts else v for v in self.inputs]
        return replace(self, inputs=inputs)


# ------------------------------------------------------------------ the compiled variable table

# kinds, in value-reference order; the numbers are the C enum rt_var_kind of model.h
KIND_CODES = {"time": 1, "state": 2, "derivative": 3, "input": 4, "output": 5, "parameter": 6, "step": 7}
TYPE_CODES = {REAL: 0, INTEGER: 1, BOOLEAN: 2}


@dataclass(frozen=True)
class VariableRow:
    """One row of the compiled variable table: one FMU variable."""

    vr: int
    kind: str        # time | state | derivative | input | output | parameter | step
    index: int       # position within its kind (runtime array S->x, S->u, S->y, S->p)
    name: str
    type: str        # Real | Integer | Boolean
    causality: str   # independent | local | output | input | parameter
    variability: str  # continuous | discrete | fixed
    initial: str | None
    unit: str
    description: str
    start: float | None
    min: float | None
    max: float | None
    derivative_of: int | None = None  # vr of the state (derivatives)


def variable_table(c: Component, step: float | None = None) -> list[VariableRow]:
    """Every variable of the FMU of ``c`` in value-reference order (vr = position):
    0 time, the states, their derivatives (continuous only), the inputs, the outputs, the
    parameters, and last the step parameter (``h_int`` or ``Ts``, default ``step`` or the
    component's). The value references of the
    shipped FMUs follow from this order and must not change.

    Variability: continuous states/derivatives/inputs/outputs are ``continuous``; a sampled
    component's states and outputs are ``discrete`` (they change only at the sample instants),
    its Real inputs ``continuous`` (the importer may change them at any communication point);
    every Boolean/Integer input, output or state is ``discrete``; parameters are ``fixed``.
    """
    rows: list[VariableRow] = []

    def add(kind, index, v: Var, causality, variability, initial, start=None, derivative_of=None):
        if v.type != REAL and variability == "continuous":
            variability = "discrete"  # FMI 2: only Reals may be continuous
        if v.variability is not None:
            variability = v.variability
        rows.append(VariableRow(len(rows), kind, index, v.name, v.type, causality, variability, initial,
                                v.unit, v.description, start, v.min, v.max, derivative_of))

    add("time", 0, Var("time", "s", "Simulation time"), "independent", "continuous", None)
    sampled = not c.continuous
    x_var = "discrete" if sampled else "continuous"
    for i, v in enumerate(c.states):
        caus = "output" if (c.continuous and c.state_is_output[i]) else "local"
        add("state", i, v, caus, x_var, "calculated")
    if c.continuous:
        for i, v in enumerate(c.states):
            add("derivative", i, Var(f"der({v.name})", derivative_unit(v.unit), f"Time derivative of {v.name}"),
                "local", "continuous", "calculated", derivative_of=1 + i)
    for i, v in enumerate(c.inputs):
        add("input", i, v, "input", "continuous", None, start=v.start if v.start is not None else 0.0)
    for i, v in enumerate(c.outputs):
        add("output", i, v, "output", x_var, "calculated")
    for i, v in enumerate(c.parameters):
        add("parameter", i, v, "parameter", "fixed", "exact", start=float(v.start))
    step_var = (Var("h_int", "s", "Internal fixed step of the Co-Simulation RK4 integrator") if c.continuous
            else Var("Ts", "s", "Sample time; communication steps must be multiples of it"))
    add("step", 0, step_var, "parameter", "fixed", "exact", start=float(c.step_default if step is None else step))
    return rows
