"""Discrete-time control laws as CasADi expressions: the common container and helpers.

Every controller of the project (TVLQR, cascade, supervisor, sensors, disturbance) is a
:class:`DiscreteLaw`: at the communication point ``t_k`` it maps the discrete state ``xd_k``,
the inputs ``u_k``, the parameters ``p`` and (TVLQR only) one row ``w_k`` of a per-sample
data table to

    y_k       = h(t_k, xd_k, u_k, p, w_k)      (outputs, read by the master at t_k)
    xd_{k+1}  = f(t_k, xd_k, u_k, p, w_k)      (state after the step t_k -> t_k + Ts)

with ``xd_0 = xd0(p)``. :meth:`DiscreteLaw.function` gives the CasADi function
``step(t, xd, u, p, w) -> (y, xd_next)`` whose generated C is the body of a Co-Simulation
FMU's doStep. Variable metadata uses :class:`fmu_build.definition.Var` and the structured
naming convention of DESIGN.md 3 (``q[1]``, ``K0[3]``, ``K[2,5]``).

The modules :mod:`tvlqr_law`, :mod:`cascade_law`, :mod:`supervisor`, :mod:`sensors` and
:mod:`disturbance` each build one law and provide a numpy reference implementation of the
same equations (written independently of the CasADi code) that the tests compare against.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from fmu_build.definition import POSITIVE, Check, Var, bound_checks, bound_message
from fmu_build.model.parameters import ParameterSet, parameter_layout, symbolic, validity_conditions


class Signals:
    """Builder for a named, documented column of scalar SX symbols (inputs, states, ...)."""

    def __init__(self, kind: str):
        self.kind = kind
        self._syms: list[ca.SX] = []
        self.vars: list[Var] = []
        self.sources: dict[str, str] = {}

    def scalar(self, name: str, unit: str, description: str, start: float | None = None,
               source: str = "") -> ca.SX:
        s = ca.SX.sym(name)
        self._syms.append(s)
        self.vars.append(Var(name, unit, description, None if start is None else float(start)))
        if source:
            self.sources[name] = source
        return s

    def vector(self, name: str, n: int, unit: str, description: str, start=None, source: str = "",
               first: int = 1) -> ca.SX:
        """``name[first]`` .. ``name[first + n - 1]``; ``start`` is a scalar or a sequence."""
        start_v = [None] * n if start is None else list(np.broadcast_to(np.asarray(start, float), (n,)))
        out = [self.scalar(f"{name}[{first + i}]", unit, f"{description} {first + i}", start_v[i], source)
               for i in range(n)]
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

    def add_model_parameters(self, pset: ParameterSet):
        """All physical parameters of :func:`parameter_layout` (unused ones are pruned later);
        returns the :class:`Params` view whose entries are the new symbols."""
        p, P = symbolic()
        for k, ((name, unit, desc), v) in enumerate(zip(parameter_layout(), pset.flat())):
            self._syms.append(p[k])
            self.vars.append(Var(name, unit, f"controller model: {desc}", float(v)))
            self.sources[name] = f"controller model parameter (parameter set '{pset.name}')"
        return P

    @property
    def sym(self) -> ca.SX:
        return ca.vertcat(*self._syms) if self._syms else ca.SX(0, 1)

    def starts(self) -> np.ndarray:
        return np.array([np.nan if v.start is None else v.start for v in self.vars], dtype=float)


@dataclass
class DiscreteLaw:
    """A discrete-time controller: ``y = h(t, xd, u, p, w)``, ``xd_next = f(t, xd, u, p, w)``."""

    name: str
    description: str
    Ts: float
    t: ca.SX
    xd: ca.SX
    u: ca.SX
    p: ca.SX
    w: ca.SX
    y: ca.SX
    xd_next: ca.SX
    xd0: ca.SX
    states: list[Var]
    inputs: list[Var]
    outputs: list[Var]
    parameters: list[Var]
    table_columns: list[Var] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)
    sources: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        sizes = {"states": (len(self.states), self.xd.numel()), "xd_next": (self.xd_next.numel(), self.xd.numel()),
                 "xd0": (self.xd0.numel(), self.xd.numel()), "inputs": (len(self.inputs), self.u.numel()),
                 "outputs": (len(self.outputs), self.y.numel()), "parameters": (len(self.parameters), self.p.numel()),
                 "table_columns": (len(self.table_columns), self.w.numel())}
        for what, (have, want) in sizes.items():
            if have != want:
                raise ValueError(f"{self.name}: {what} has {have} entries, expected {want}")
        names = [v.name for v in self.states + self.inputs + self.outputs + self.parameters + self.table_columns]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"{self.name}: duplicate variable names {dupes}")
        others = ca.vertcat(self.t, self.xd, self.u, self.w)
        if ca.depends_on(self.xd0, others):
            raise ValueError(f"{self.name}: the initial state may depend on parameters only")
        for c in self.checks:
            if ca.depends_on(c.expr, others):
                raise ValueError(f"{self.name}: check '{c.message}' may depend on parameters only")

    def check_parameters(self, p=None) -> None:
        """Raise ``ValueError`` with the message of the first violated check (as the FMU would
        return fmi2Error at initialization)."""
        p = self.defaults() if p is None else np.asarray(p, float)
        if not np.all(np.isfinite(p)):
            bad = self.parameters[int(np.flatnonzero(~np.isfinite(p))[0])].name
            raise ValueError(f"{self.name}: parameter {bad} is not finite")
        for c in self.checks:
            value = float(ca.Function("check", [self.p], [c.expr])(p))
            if not value > 0:
                raise ValueError(f"{self.name}: {c.message} (value = {value:.6g})")

    # --- CasADi functions -----------------------------------------------------------------------

    def function(self) -> ca.Function:
        """``step(t, xd, u, p, w) -> (y, xd_next)``."""
        return ca.Function(self.name, [self.t, self.xd, self.u, self.p, self.w], [self.y, self.xd_next],
                           ["t", "xd", "u", "p", "w"], ["y", "xd_next"])

    def initial_state_function(self) -> ca.Function:
        return ca.Function(f"{self.name}_xd0", [self.p], [self.xd0], ["p"], ["xd0"])

    # --- metadata ----------------------------------------------------------------------------------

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
               "parameters": self.parameters, "table_columns": self.table_columns}[kind]
        for i, v in enumerate(seq):
            if v.name == name:
                return i
        raise KeyError(f"{self.name}: no {kind[:-1]} named {name!r}")

    def output_dependencies(self) -> dict[str, list[str]]:
        """Direct feedthrough: output name -> names of the inputs it depends on at the same t_k
        (structural, from CasADi's sparsity), for the master's connection-graph ordering."""
        out = {}
        for i, v in enumerate(self.outputs):
            dep = ca.which_depends(self.y[i], self.u, 1, False) if self.u.numel() else []
            out[v.name] = [self.inputs[j].name for j, d in enumerate(dep) if d]
        return out

    # --- numerics ----------------------------------------------------------------------------------

    def step(self, t: float, xd, u, p=None, w=None, fn: ca.Function | None = None):
        """Evaluate one step numerically; returns ``(y, xd_next)`` as 1-D arrays."""
        fn = fn or self.function()
        p = self.defaults() if p is None else p
        w = np.zeros(self.w.numel()) if w is None else w
        y, xn = fn(t, np.asarray(xd, float), np.asarray(u, float), np.asarray(p, float), np.asarray(w, float))
        return np.array(y).ravel(), np.array(xn).ravel()

    def initial_state(self, p=None) -> np.ndarray:
        p = self.defaults() if p is None else p
        return np.array(self.initial_state_function()(p)).ravel()


def prune_parameters(p: Signals, exprs: list[ca.SX], P=None, checks=()) -> tuple[ca.SX, list[Var], list[Check]]:
    """Drop the model parameters that none of ``exprs`` depends on (controller parameters stay).

    Returns the kept symbols, their metadata and the validity checks: ``checks`` (pairs
    ``(expr, message)``, the condition holds when ``expr > 0``; :class:`Bound` pairs also set
    the parameter's min/max) plus the model's :func:`validity_conditions` of ``P`` that involve
    only kept parameters.
    """
    p.vars = with_bounds(p.vars, checks)
    sym = p.sym
    used = np.zeros(sym.numel(), dtype=bool)
    for e in exprs:
        if e.numel():
            used |= np.array(ca.which_depends(e, sym, 1, False), dtype=bool)
    model_names = {name for name, _, _ in parameter_layout()}
    keep = [used[i] or v.name not in model_names for i, v in enumerate(p.vars)]
    idx = [i for i in range(len(p.vars)) if keep[i]]
    out = [Check(ca.SX(e), m) for e, m in checks]
    if P is not None:
        for expr, message in validity_conditions(P):
            e = ca.SX(expr)
            dep = np.array(ca.which_depends(e, sym, 1, False), dtype=bool)
            if dep.any() and all(keep[i] for i in np.flatnonzero(dep)):
                out.append(Check(e, message))
    return (ca.vertcat(*[sym[i] for i in idx]) if idx else ca.SX(0, 1)), [p.vars[i] for i in idx], out


class Bound(tuple):
    """A range check ``lo <= s <= hi`` of one parameter, usable as an ``(expr, message)`` pair.

    :func:`prune_parameters` also writes the range into the parameter's :class:`Var` (min/max
    in modelDescription.xml); expression and message come from the same
    :func:`fmu_build.definition.bound_checks` the FMU definitions use, so they cannot disagree.
    """

    def __new__(cls, s, name: str, lo: float | None, hi: float | None):
        v = Var(name, min=lo, max=hi)
        exprs = [c.expr for c in bound_checks(ca.vertcat(s), [v])]
        expr = exprs[0] if len(exprs) == 1 else ca.fmin(exprs[0], exprs[1])
        self = super().__new__(cls, (expr, bound_message(v)))
        self.name, self.lo, self.hi = name, lo, hi
        self.on_symbol = bool(ca.SX(s).is_symbolic())
        return self


def positive(s, name: str) -> Bound:
    return Bound(s, name, POSITIVE, None)


def nonnegative(s, name: str) -> Bound:
    return Bound(s, name, 0.0, None)


def unit_interval(s, name: str) -> Bound:
    """A switch or blend: 0 <= s <= 1."""
    return Bound(s, name, 0.0, 1.0)


def with_bounds(variables: list[Var], checks) -> list[Var]:
    """``variables`` with the min/max of the :class:`Bound` checks on them."""
    bounds = {c.name: c for c in checks if isinstance(c, Bound) and c.on_symbol}
    return [replace(v, min=bounds[v.name].lo, max=bounds[v.name].hi) if v.name in bounds else v
            for v in variables]


def unpack(variables: list[Var], values) -> dict[str, object]:
    """Group a flat vector by base name: ``{"K0": array(6), "use_coriolis": float, ...}``."""
    groups: dict[str, list[float]] = {}
    scalar: dict[str, bool] = {}
    for v, x in zip(variables, np.asarray(values, float)):
        base = v.name.split("[")[0]
        groups.setdefault(base, []).append(float(x))
        scalar[base] = "[" not in v.name
    return {k: (vals[0] if scalar[k] else np.array(vals)) for k, vals in groups.items()}


class NumericModel:
    """Numeric model quantities for the numpy reference implementations of the laws.

    Built from the model's Lagrangian route (mass matrix 2.35, Coriolis matrix 2.36 from
    Christoffel symbols, gravity 2.38 from the potential energy), not from the recursive
    Newton-Euler pass the CasADi laws use, so the references are independent of that choice.
    """

    def __init__(self, pset: ParameterSet):
        from dataclasses import replace

        from fmu_build.model import kinematics as kin
        from fmu_build.model import system

        P = pset.params
        q = ca.SX.sym("q", 9)
        qd = ca.SX.sym("qd", 9)
        m = list(P.m)
        m[7] = m[8] = 0.0
        Pr = replace(P, m=m)
        self._f = {
            "D": ca.Function("D", [q], [system.mass_matrix(q, P)]),
            "C": ca.Function("C", [q, qd], [system.coriolis_matrix(q, qd, P)]),
            "g": ca.Function("g", [q], [system.gravity_vector(q, P)]),
            "g_r": ca.Function("g_r", [q], [system.gravity_vector(q, Pr)[:7]]),
            "T": ca.Function("T", [q], [system.tool_pose(q, P)]),
            "J": ca.Function("J", [q], [kin.tool_jacobian(q, P.d)]),
            "Jdot": ca.Function("Jdot", [q, qd], [kin.tool_jacobian_dot(q, qd, P.d)]),
        }

    def _eval(self, key, *args):
        return np.array(self._f[key](*[np.asarray(a, float) for a in args]))

    def mass_matrix(self, q):
        return self._eval("D", q)

    def coriolis_matrix(self, q, qd):
        return self._eval("C", q, qd)

    def gravity(self, q):
        return self._eval("g", q).ravel()

    def robot_gravity(self, q):
        return self._eval("g_r", q).ravel()

    def tool_pose(self, q):
        return self._eval("T", np.r_[np.asarray(q, float)[:7], 0.0, 0.0])

    def tool_jacobian(self, q):
        return self._eval("J", np.r_[np.asarray(q, float)[:7], 0.0, 0.0])

    def tool_jacobian_dot(self, q, qd):
        return self._eval("Jdot", np.r_[np.asarray(q, float)[:7], 0.0, 0.0], np.r_[np.asarray(qd, float)[:7], 0.0, 0.0])
