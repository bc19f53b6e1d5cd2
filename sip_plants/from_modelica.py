"""The second build route: plant FMUs from the Modelica package ``modelica/SIPCosim`` (issue 13).

pymoca translates a Modelica model into a CasADi DAE residual ``F(t, x, xdot, z, u, c, p) = 0``.
This module turns that residual into the explicit ODE ``xdot = f(x, u, p)`` a
:class:`~fmu_build.contract.Component` needs, by the symbolic elimination a Modelica tool performs
(each equation that is affine in one unknown with a constant coefficient defines that unknown;
what remains is the small linear system of the joint accelerations, solved symbolically), and
gives it the FMU's variable names. ``fmu_build.fmu.build_fmu`` then generates C and packs the
FMU exactly as for the Python-built plants, so the two routes can be compared call by call.

Only SphericalPendulumCartesian is built this way (the issue's minimum); the robot models are
translated and checked in tests/modelica, but this elimination is quadratic in the number of
unknowns and did not finish for the robot's 480 in 10 minutes, so they have no Modelica route.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import numpy as np

from fmu_build.contract import CONTINUOUS, Check, Component, Range

PACKAGE = "SIPCosim"
MODELS = {  # FMU name -> Modelica class
    "SphericalPendulumCartesian": "SIPCosim.Plants.SphericalPendulumCartesian",
    "SphericalPendulumRobot": "SIPCosim.Plants.SphericalPendulumRobot",
    "SphericalPendulumRobotElastic": "SIPCosim.Plants.SphericalPendulumRobotElastic",
}
BUILDABLE = ("SphericalPendulumCartesian",)


PIVOT_MIN = 1e-9  # smallest constant coefficient the elimination divides by


class ModelicaError(RuntimeError):
    """pymoca failed, or the translated model is not what the build needs."""


def modelica_dir() -> Path:
    """The folder that holds ``SIPCosim/`` (a source checkout's ``modelica/``)."""
    for cand in (Path(__file__).resolve().parent.parent / "modelica", Path.cwd() / "modelica"):
        if (cand / PACKAGE / "package.mo").is_file():
            return cand
    raise ModelicaError("modelica/SIPCosim/package.mo not found: the Modelica route needs a source checkout")


class _Collect(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


def translate(class_name: str, folder: Path | None = None):
    """pymoca's CasADi model of ``class_name``; a failure raises :class:`ModelicaError` with
    pymoca's message (nothing is skipped: a file pymoca skips or an unbalanced system fails)."""
    try:
        from pymoca.backends.casadi.api import transfer_model
    except ImportError as e:  # pragma: no cover - pymoca is a dependency
        raise ModelicaError(f"pymoca is not installed ({e})") from e
    folder = folder or modelica_dir()
    log = logging.getLogger("pymoca")
    handler = _Collect()
    log.addHandler(handler)
    try:
        model = transfer_model(str(folder), class_name, {"check_balanced": False})
    except Exception as e:
        raise ModelicaError(f"pymoca cannot translate {class_name}: {type(e).__name__}: {e}") from e
    finally:
        log.removeHandler(handler)
    skipped = [m for m in handler.messages if m.startswith("Skipping")]
    if skipped:
        raise ModelicaError(f"pymoca skipped files while translating {class_name}: {skipped}")
    n_unknown = sum(v.symbol.numel() for v in model.states + model.alg_states)
    n_eq = sum(e.numel() for e in model.equations)
    if n_unknown != n_eq:
        raise ModelicaError(f"{class_name}: {n_eq} equations for {n_unknown} unknowns (not balanced)")
    return model


def _flat(value) -> list:
    if isinstance(value, (list, tuple)):
        return [e for v in value for e in _flat(v)]
    if isinstance(value, ca.MX):
        return [value[k] for k in range(value.numel())]
    return [value]


def _entries(value, n: int) -> list | None:
    """A pymoca attribute value (number, list, MX) as n scalar entries (MX or number)."""
    flat = _flat(value)
    if len(flat) == n:
        return flat
    return flat * n if len(flat) == 1 else None


def scalar_names(variables) -> list[str]:
    """Scalar names of pymoca variables: ``x`` or ``x[k]`` (1-based), in veccat order."""
    out = []
    for v in variables:
        name, n = v.symbol.name(), v.symbol.numel()
        out += [name] if n == 1 else [f"{name}[{k}]" for k in range(1, n + 1)]
    return out


@dataclass
class DaeSX:
    """The translated DAE in SX with named scalar entries.

    ``p`` are the independent parameters (numeric defaults ``p_default``); parameters whose
    Modelica binding is an expression (e.g. ``final`` DH-frame values of a record) are
    substituted by that expression."""

    name: str
    x: ca.SX
    xdot: ca.SX
    z: ca.SX
    u: ca.SX
    p: ca.SX
    residual: ca.SX
    x_names: list[str]
    z_names: list[str]
    u_names: list[str]
    p_names: list[str]
    p_default: np.ndarray
    initial_residual: ca.SX


def to_sx(model, name: str = "model") -> DaeSX:
    """Expand pymoca's MX residual to SX and resolve the parameter bindings."""
    params = model.parameters
    p_names_all = scalar_names(params)
    mx_all = ca.veccat(*[v.symbol for v in params]) if params else ca.MX(0, 1)
    indep_idx, dep_values = [], {}
    values: list = []
    for v in params:
        n = v.symbol.numel()
        if v.symbol.size2() > 1:
            raise ModelicaError(f"{name}: matrix parameter {v.symbol.name()} (only scalars and vectors are supported)")
        vals = _entries(v.value, n)
        if vals is None:
            raise ModelicaError(f"{name}: cannot read the value of parameter {v.symbol.name()}: {v.value!r}")
        values += vals
    for i, val in enumerate(values):
        if isinstance(val, ca.MX) and not val.is_constant():
            dep_values[i] = val
        else:
            f = float(ca.evalf(val)) if isinstance(val, ca.MX) else float(val)
            if not np.isfinite(f):
                raise ModelicaError(f"{name}: parameter {p_names_all[i]} has no default value")
            indep_idx.append(i)
            values[i] = f
    p = ca.SX.sym("p", len(indep_idx))
    full = [None] * len(values)
    for k, i in enumerate(indep_idx):
        full[i] = p[k]
    if dep_values:
        dep_keys = sorted(dep_values)
        g = ca.Function("bindings", [mx_all], [ca.vertcat(*[dep_values[i] for i in dep_keys])]).expand()
        placeholder = ca.SX.sym("dep", len(dep_keys))
        for k, i in enumerate(dep_keys):
            full[i] = placeholder[k]
        for _ in range(10):  # bindings may refer to other bindings
            cur = ca.vertcat(*full)
            new = g(cur)
            for k, i in enumerate(dep_keys):
                full[i] = new[k]
            if not ca.depends_on(ca.vertcat(*full), placeholder):
                break
        else:
            raise ModelicaError(f"{name}: cyclic parameter bindings")
    p_full = ca.vertcat(*full) if full else ca.SX(0, 1)
    consts = [float(ca.evalf(c.value)) if isinstance(c.value, ca.MX) else c.value for c in model.constants]
    c_num = ca.DM(np.array(consts, float).reshape(-1, 1)) if consts else ca.DM(0, 1)

    f = model.dae_residual_function.expand()
    fi = model.initial_residual_function.expand() if model.initial_equations else None
    x = ca.SX.sym("x", f.size1_in(1))
    xd = ca.SX.sym("xdot", f.size1_in(2))
    z = ca.SX.sym("z", f.size1_in(3))
    u = ca.SX.sym("u", f.size1_in(4))
    t = ca.SX.sym("t")
    res = f(t, x, xd, z, u, c_num, p_full)
    if ca.depends_on(res, t):
        raise ModelicaError(f"{name}: the plant equations depend on time explicitly")
    init = fi(0, x, xd, z, u, c_num, p_full) if fi is not None else ca.SX(0, 1)
    return DaeSX(name=name, x=x, xdot=xd, z=z, u=u, p=p, residual=res,
                 x_names=scalar_names(model.states), z_names=scalar_names(model.alg_states),
                 u_names=scalar_names(model.inputs), p_names=[p_names_all[i] for i in indep_idx],
                 p_default=np.array([values[i] for i in indep_idx], float), initial_residual=init)


def parameter_values(model, name: str = "model") -> dict[str, float]:
    """Every parameter of a translated model (scalar names) at its default, bindings evaluated
    (e.g. the DH-frame values ``link1.comDH[k]`` of the records)."""
    dae = to_sx(model, name)
    all_names = scalar_names(model.parameters)
    mx_all = ca.veccat(*[v.symbol for v in model.parameters])
    values: list = []
    for v in model.parameters:
        values += _entries(v.value, v.symbol.numel())
    defaults = dict(zip(dae.p_names, dae.p_default))
    # evaluate every binding from the independent defaults (bindings may use other bindings)
    indep = ca.MX.sym("indep", len(dae.p_names))
    exprs = []
    for n, val, sym in zip(all_names, values, ca.vertsplit(mx_all)):
        exprs.append(ca.MX(val) if n not in defaults else sym)
    full = ca.vertcat(*[indep[dae.p_names.index(n)] if n in defaults else ca.MX(0) for n in all_names])
    g = ca.Function("g", [mx_all], [ca.vertcat(*exprs)])
    for _ in range(10):
        full = g(full)
    out = np.array(ca.Function("h", [indep], [full])(dae.p_default)).ravel()
    return dict(zip(all_names, out.tolist()))


def eliminate(equations: list, unknowns: list) -> dict[int, ca.SX]:
    """Solve ``equations(unknowns) = 0`` symbolically, as a Modelica tool's tearing would.

    Repeatedly: an equation affine in an unknown with a constant, nonzero coefficient defines
    that unknown, which is substituted everywhere; equations with a single unknown go first.
    The rest must be linear in the rest of the unknowns (the joint accelerations) and is solved
    with a symbolic linear solve. Returns unknown index -> expression free of every unknown."""
    eqs = list(equations)
    unk = {i: u for i, u in enumerate(unknowns)}
    names = {u.name(): i for i, u in unk.items()}
    sol: dict[int, ca.SX] = {}

    def deps(e):
        return {names[s.name()] for s in ca.symvar(e) if s.name() in names and names[s.name()] in unk}

    def substitute(k, expr):
        nonlocal eqs
        sym = unk.pop(k)
        if eqs:
            eqs = list(ca.vertsplit(ca.substitute(ca.vertcat(*eqs), sym, expr)))
        for j in list(sol):
            sol[j] = ca.substitute(sol[j], sym, expr)
        sol[k] = expr

    while eqs:
        best = None
        for j, e in enumerate(eqs):
            d = deps(e)
            if not d:
                if not ca.is_equal(ca.simplify(e), ca.SX(0)) and not (e.is_constant() and float(ca.evalf(e)) == 0):
                    raise ModelicaError("an equation holds no unknown and is not 0 = 0 (over-determined)")
                best = ("drop", j)
                break
            cand = []
            for k in sorted(d):
                coef = ca.jacobian(e, unk[k])
                if coef.is_constant():
                    c = float(ca.evalf(coef))
                    # a pivot like cos(pi/2) = 6e-17 is zero in exact arithmetic: never divide by it
                    if abs(c) > PIVOT_MIN:
                        cand.append((abs(c), k, c))
            if cand:
                _, k, c = max(cand)
                if best is None or len(d) == 1:
                    best = ("solve", j, k, c)
                if len(d) == 1:
                    break
        if best is None:
            break
        if best[0] == "drop":
            eqs.pop(best[1])
            continue
        _, j, k, coef = best
        e = eqs.pop(j)
        rest = ca.substitute(e, unk[k], ca.SX(0))
        substitute(k, -rest / coef)
    if eqs:
        keys = sorted(unk)
        v = ca.vertcat(*[unk[k] for k in keys])
        E = ca.vertcat(*eqs)
        if len(eqs) != len(keys):
            raise ModelicaError(f"{len(eqs)} equations left for {len(keys)} unknowns")
        A = ca.jacobian(E, v)
        if ca.depends_on(A, v):
            raise ModelicaError("the remaining equations are not linear in the remaining unknowns")
        b = -ca.substitute(E, v, ca.SX.zeros(v.shape))
        xs = ca.solve(A, b)
        for n, k in enumerate(keys):
            substitute(k, xs[n])
    if unk:
        raise ModelicaError(f"unknowns left undetermined: {[u.name() for u in unk.values()]}")
    return sol


def explicit_ode(dae: DaeSX) -> ca.SX:
    """``xdot(x, u, p)`` of the translated DAE."""
    v = ca.vertcat(dae.xdot, dae.z)
    syms = [v[k] for k in range(v.numel())]
    sol = eliminate(list(ca.vertsplit(dae.residual)), syms)
    return ca.vertcat(*[sol[k] for k in range(dae.xdot.numel())])


def initial_state(dae: DaeSX) -> ca.SX:
    """``x0(p)`` from the initial equations (which must fix every state directly)."""
    syms = [dae.x[k] for k in range(dae.x.numel())]
    sol = eliminate(list(ca.vertsplit(dae.initial_residual)), syms)
    return ca.vertcat(*[sol[k] for k in range(dae.x.numel())])


# --------------------------------------------------------------------------------------------
# SphericalPendulumCartesian: Modelica names -> FMU names
# --------------------------------------------------------------------------------------------

CARTESIAN_STATES = {"qp[1]": "q[8]", "qp[2]": "q[9]", "qpd[1]": "qd[8]", "qpd[2]": "qd[9]",
                    **{f"r[{k}]": f"r[{k}]" for k in (1, 2, 3)}, **{f"rd[{k}]": f"rd[{k}]" for k in (1, 2, 3)}}


def fmu_parameter_name(modelica_name: str) -> str:
    """Modelica parameter name -> FMU parameter name (records link<i> -> m[i], com[i,k], I[i,k])."""
    if modelica_name.startswith("link"):
        body, _, field = modelica_name[4:].partition(".")
        if field == "mass":
            return f"m[{body}]"
        for f, fmu in (("com[", "com"), ("inertia[", "I")):
            if field.startswith(f):
                return f"{fmu}[{body},{field[len(f):-1]}]"
        return modelica_name  # rotX, origin: not FMU parameters
    return modelica_name


def _reorder(sym_names: list[str], sym: ca.SX, wanted: list[str], what: str) -> ca.SX:
    index = {n: k for k, n in enumerate(sym_names)}
    missing = [n for n in wanted if n not in index]
    if missing:
        raise ModelicaError(f"the Modelica model has no {what} {missing}")
    return ca.vertcat(*[sym[index[n]] for n in wanted])


def cartesian_plant_from_modelica(folder: Path | None = None) -> Component:
    """SphericalPendulumCartesian from modelica/SIPCosim through pymoca, with the variable names,
    metadata, validity checks and integrator step of the Python-built definition; the parameter
    defaults are the Modelica ones (equal to the TOML data, tests/modelica/test_parameters.py)."""
    from .plants import cartesian_plant

    ref = cartesian_plant()
    dae = to_sx(translate(MODELS["SphericalPendulumCartesian"], folder), "SphericalPendulumCartesian")
    xdot = explicit_ode(dae)
    x0 = initial_state(dae)
    # states and inputs in the FMU's order
    mo_state = {fmu: mo for mo, fmu in CARTESIAN_STATES.items()}
    state_names = [v.name for v in ref.states]
    x_order = [dae.x_names.index(mo_state[n]) for n in state_names]
    x = ca.SX.sym("x", len(x_order))
    u = ca.SX.sym("u", len(ref.inputs))
    x_mo = [None] * len(x_order)
    for k, i in enumerate(x_order):
        x_mo[i] = x[k]
    u_mo_order = [dae.u_names.index(v.name) for v in ref.inputs]
    u_mo = [None] * len(u_mo_order)
    for k, i in enumerate(u_mo_order):
        u_mo[i] = u[k]
    if any(e is None for e in u_mo):
        raise ModelicaError(f"Modelica inputs {dae.u_names} differ from the FMU's {[v.name for v in ref.inputs]}")
    # parameters: the FMU's, in its order; the others keep their Modelica defaults
    fmu_names = [fmu_parameter_name(n) for n in dae.p_names]
    p = ca.SX.sym("p", len(ref.parameters))
    p_mo = []
    defaults = {}
    for n, fmu, dflt in zip(dae.p_names, fmu_names, dae.p_default):
        if fmu in [v.name for v in ref.parameters]:
            k = [v.name for v in ref.parameters].index(fmu)
            p_mo.append(p[k])
            defaults[fmu] = float(dflt)
        else:
            p_mo.append(ca.SX(float(dflt)))
    missing = [v.name for v in ref.parameters if v.name not in defaults]
    if missing:
        raise ModelicaError(f"the Modelica model has no parameters for the FMU parameters {missing}")
    args = [dae.x, dae.u, dae.p]
    vals = [ca.vertcat(*x_mo), ca.vertcat(*u_mo), ca.vertcat(*p_mo)]
    xdot_fmu = ca.substitute([xdot], args, vals)[0]
    xdot_fmu = ca.vertcat(*[xdot_fmu[i] for i in x_order])
    x0_fmu = ca.substitute([x0], args, vals)[0]
    x0_fmu = ca.vertcat(*[x0_fmu[i] for i in x_order])
    if ca.depends_on(x0_fmu, ca.vertcat(x, u)):
        raise ModelicaError("the initial equations must fix the states from parameters only")
    params = [replace(v, start=defaults[v.name]) for v in ref.parameters]  # ranges: min/max kept
    checks = [Check(ca.substitute(ca.SX(e), ref.p, p), m) for c in ref.checks if not isinstance(c, Range)
              for e, m in c.conditions()]
    return Component(kind=CONTINUOUS,
        name=ref.name, description=ref.description + " (built from modelica/SIPCosim through pymoca)",
        x=x, u=u, p=p, xdot=xdot_fmu, y=ca.SX(0, 1), x0=x0_fmu, states=ref.states, inputs=ref.inputs,
        outputs=[], parameters=params, state_is_output=ref.state_is_output, checks=checks, h_int=ref.h_int)


FACTORIES: dict[str, Callable[[], Component]] = {"SphericalPendulumCartesian": cartesian_plant_from_modelica}


def build_from_modelica(out: Path, *, force: bool = False, progress: Callable[[str], None] | None = None,
                        names: list[str] | None = None) -> list[Path]:
    """``cosim build --from modelica``: the plant FMUs that have a Modelica build route."""
    import time

    from fmu_build.fmu import build_fmu

    names = names or list(BUILDABLE)
    unknown = [n for n in names if n not in FACTORIES]
    if unknown:
        raise ModelicaError(f"no Modelica build route for {unknown}; available: {list(FACTORIES)}")
    paths = []
    for n in names:
        t0 = time.perf_counter()
        paths.append(build_fmu(FACTORIES[n](), Path(out), force=force))
        if progress:
            progress(f"{n} (from {MODELS[n]} via pymoca): {time.perf_counter() - t0:.1f} s")
    return paths
