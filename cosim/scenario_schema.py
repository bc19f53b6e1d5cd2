"""The scenario file format: its keys, the :class:`Scenario` it becomes, and its checks.

:func:`scenario_from_dict` checks a parsed TOML table against the schema without touching
FMUs (types, unknown keys with suggestions, unknown FMU instance names, ranges, inputs
connected twice); every mistake is a :class:`ScenarioError` naming the file, the key and
what was expected. The format itself is described in :mod:`cosim.scenario`.
"""

from __future__ import annotations

import difflib
import json
import math
import re
from dataclasses import dataclass, field
from typing import Any

from .limits import LIMIT_KEYS, Limits

DEFAULT_FMU_DIR = "build/fmus"
COUPLINGS = ("gauss-seidel", "jacobi")

TOP_KEYS = {
    "name": "a string",
    "description": "a string",
    "start_time": "a number of seconds (default 0)",
    "stop_time": "a positive number of seconds",
    "step_size": "a positive number of seconds (default 0.001)",
    "coupling": 'one of "gauss-seidel", "jacobi"',
    "fmu_dir": 'a folder, relative to the working directory (default "build/fmus")',
    "fmus": "a table of FMU instances: [fmus.<name>] with file = ...",
    "connections": "an array of tables [[connections]] with from = ..., to = ...",
    "record": "a table with variables = [...] and interval = k",
    "metrics": "a table of metric signals and settings",
    "limits": "a table with q_deg, qd_deg_s, tau_nm (7 values each)",
}
FMU_KEYS = {"file": "an FMU file name", "parameters": "a table of parameter and start values",
            "description": "a string"}

# metric signals (name -> number of scalars) and settings; cosim.metrics uses the same names
METRIC_SIGNALS = {
    "q": 9, "qd": 9, "tau": 7,          # actual joint angles, velocities, plant torque input
    "q_d": 9, "qd_d": 9, "tau_d": 7,    # desired swing-up trajectory (4.1-4.8)
    "r": 3, "rd": 3,                    # tool attachment point and its velocity (rd optional)
    "r_d": 3, "rd_d": 3,                # desired Cartesian trajectory of the inner loop (4.20)
    "e_r": 3, "e_rd": 3,                # or its position / velocity errors directly (5.6, 5.7)
    "switch": 1,                        # > 0.5 once the cascade controller is active (4.31)
}
METRIC_SETTINGS = {
    "upright_tolerance_deg": "a positive number (default 2.0, eq. 4.30)",
    "kept_tolerance_deg": "a positive number: how far the pendulum may deflect after the "
                          "switch and still count as up (default: upright_tolerance_deg)",
    "fade_time_s": "a number >= 0 (default 0.1, T_f of eq. 4.31)",
    "swingup_end_s": "a positive number: when the swing-up counts as finished if no switch signal",
    "tool_reference": '"initial" (r at t = 0), [x, y, z] in m, or "<fmu>.<var>[a..b]": the '
                      "initial value of these 3 variables",
    "limit_cycle_window_s": "a positive number: the last seconds over which the pendulum "
                            "amplitude limit_cycle_amplitude_deg is taken (default 2.0)",
}

SIGNAL_SETTINGS = ("tool_reference",)  # settings that may name variables


def _is_refs(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(r, tuple) for r in v)


def metric_refs(metrics: dict) -> list[tuple[str, str]]:
    """Every variable the metrics read (signals and signal-valued settings)."""
    out: list[tuple[str, str]] = []
    for k, v in metrics.items():
        if k in METRIC_SIGNALS or (k in SIGNAL_SETTINGS and _is_refs(v)):
            out += [r for r in v if r not in out]
    return out


_FMU_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_RANGE = re.compile(r"(\d+)\.\.(\d+)")


class ScenarioError(ValueError):
    """A mistake in a scenario file: names the file, the key and what was expected."""

    def __init__(self, file: str, key: str, message: str, expected: str | None = None,
                 hint: str | None = None):
        self.file, self.key, self.message = file, key, message
        self.expected, self.hint = expected, hint
        text = f"{file}: {key}: {message}"
        if expected:
            text += f"; expected {expected}"
        if hint:
            text += f" ({hint})"
        super().__init__(text)



# ------------------------------------------------------------------ data classes


@dataclass(frozen=True)
class Connection:
    src: tuple[str, str]  # (fmu, variable)
    dst: tuple[str, str]
    key: str              # e.g. "connections[3]"

    def __str__(self) -> str:
        return f"{self.src[0]}.{self.src[1]} -> {self.dst[0]}.{self.dst[1]}"


@dataclass
class FmuSpec:
    name: str
    file: str
    parameters: dict[str, Any] = field(default_factory=dict)
    parameter_keys: dict[str, str] = field(default_factory=dict)  # scalar name -> key
    description: str = ""


@dataclass
class Scenario:
    """A parsed, schema-checked scenario (no FMU was opened)."""

    name: str
    description: str
    source: str                       # file path, or "<string>"
    text: str                         # the TOML text as written
    stop_time: float
    start_time: float
    step_size: float
    coupling: str
    fmu_dir: str
    fmus: dict[str, FmuSpec]
    connections: list[Connection]
    record: list[tuple[tuple[str, str], str]]  # ((fmu, var), key)
    record_interval: int
    metrics: dict[str, Any]                    # signals expanded to lists of (fmu, var)
    limits: Limits

    @property
    def n_steps(self) -> int:
        return int(round((self.stop_time - self.start_time) / self.step_size))

    def error(self, key: str, message: str, expected: str | None = None,
              hint: str | None = None) -> ScenarioError:
        return ScenarioError(self.source, key, message, expected, hint)

    def to_dict(self) -> dict:
        """Everything the run used, with vectors expanded (written as scenario.resolved.json)."""
        signals = {k: [f"{f}.{v}" for f, v in val] for k, val in self.metrics.items()
                   if k in METRIC_SIGNALS}
        settings = {k: ([f"{r[0]}.{r[1]}" for r in v] if k in SIGNAL_SETTINGS and _is_refs(v)
                        else v)
                    for k, v in self.metrics.items() if k not in METRIC_SIGNALS}
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "start_time": self.start_time,
            "stop_time": self.stop_time,
            "step_size": self.step_size,
            "n_steps": self.n_steps,
            "coupling": self.coupling,
            "fmu_dir": self.fmu_dir,
            "fmus": {n: {"file": s.file, "parameters": s.parameters} for n, s in self.fmus.items()},
            "connections": [{"from": f"{c.src[0]}.{c.src[1]}", "to": f"{c.dst[0]}.{c.dst[1]}"}
                            for c in self.connections],
            "record": {"variables": [f"{f}.{v}" for (f, v), _ in self.record],
                       "interval": self.record_interval},
            "metrics": {"signals": signals, "settings": settings},
            "limits": self.limits.as_dict(),
        }


# ------------------------------------------------------------------ helpers


def _typename(v: Any) -> str:
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, (int, float)):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "an array"
    if isinstance(v, dict):
        return "a table"
    return type(v).__name__


def _show(v: Any) -> str:
    s = json.dumps(v) if isinstance(v, (str, int, float, bool, list, dict)) else repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def suggest(name: str, candidates, n: int = 3) -> str:
    """' (did you mean "a", "b"?)' for close matches, else ''."""
    m = difflib.get_close_matches(name, list(candidates), n=n, cutoff=0.6)
    return f"did you mean {', '.join(json.dumps(x) for x in m)}?" if m else ""


def expand_name(name: str) -> list[str]:
    """``q[1..3]`` -> ``q[1], q[2], q[3]``; at most one range per name."""
    ms = list(_RANGE.finditer(name))
    if not ms:
        return [name]
    if len(ms) > 1:
        raise ValueError("only one range a..b per name is supported")
    m = ms[0]
    a, b = int(m[1]), int(m[2])
    if b < a:
        raise ValueError(f"range {a}..{b} is empty (write the lower index first)")
    return [name[: m.start()] + str(i) + name[m.end():] for i in range(a, b + 1)]


def split_ref(ref: str) -> tuple[str, str]:
    """``"plant.q[1]"`` -> ``("plant", "q[1]")`` (the FMU name is everything up to the first dot)."""
    fmu, dot, var = ref.partition(".")
    if not dot or not fmu or not var:
        raise ValueError("must be <fmu>.<variable>")
    if not _FMU_NAME.match(fmu):
        raise ValueError(f"FMU instance name {fmu!r} is not an identifier")
    return fmu, var


class _Checker:
    def __init__(self, source: str):
        self.source = source

    def err(self, key: str, message: str, expected: str | None = None, hint: str | None = None):
        return ScenarioError(self.source, key, message, expected, hint)

    def number(self, v: Any, key: str, *, positive=False, nonneg=False, expected=None) -> float:
        exp = expected or ("a positive number" if positive else "a number")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.err(key, f"{_show(v)} is {_typename(v)}", exp)
        v = float(v)
        if not math.isfinite(v) or (positive and v <= 0) or (nonneg and v < 0):
            raise self.err(key, f"{_show(v)} is out of range", exp)
        return v

    def string(self, v: Any, key: str, expected: str = "a string") -> str:
        if not isinstance(v, str):
            raise self.err(key, f"{_show(v)} is {_typename(v)}", expected)
        return v

    def table(self, v: Any, key: str, expected: str) -> dict:
        if not isinstance(v, dict):
            raise self.err(key, f"{_show(v)} is {_typename(v)}", expected)
        return v

    def keys(self, d: dict, allowed: dict[str, str], prefix: str) -> None:
        for k in d:
            if k not in allowed:
                s = suggest(k, allowed)
                if prefix and k in TOP_KEYS:
                    s = (f"{k} is a top-level key: in TOML it belongs to the table above it "
                         "unless written before the first [table] header")
                raise self.err(f"{prefix}{k}", "unknown key",
                               "one of " + ", ".join(allowed), s or None)

    def refs(self, spec: Any, key: str, fmus: dict, expected: str) -> list[tuple[str, str]]:
        """Expand ``"fmu.var[1..n]"`` into scalar references to declared FMU instances."""
        self.string(spec, key, expected)
        try:
            fmu, var = split_ref(spec)
            names = expand_name(var)
        except ValueError as e:
            raise self.err(key, f"{_show(spec)}: {e}", expected) from None
        if fmu not in fmus:
            s = suggest(fmu, fmus)
            raise self.err(key, f"{_show(spec)}: unknown FMU {fmu!r}",
                           "one of the instances declared under [fmus]: " + ", ".join(fmus),
                           s or None)
        return [(fmu, n) for n in names]


# ------------------------------------------------------------------ the schema checks


def scenario_from_dict(data: dict, source: str = "<dict>", text: str = "",
                       default_name: str = "scenario") -> Scenario:
    """Schema-check a decoded scenario table; the sections in the order of the file format."""
    c = _Checker(source)
    c.keys(data, TOP_KEYS, "")
    name = c.string(data.get("name", default_name), "name")
    description = c.string(data.get("description", ""), "description")
    if "stop_time" not in data:
        raise c.err("stop_time", "missing", "a positive number of seconds, e.g. stop_time = 10.0")
    start = c.number(data.get("start_time", 0.0), "start_time", expected="a number of seconds")
    stop = c.number(data["stop_time"], "stop_time",
                    expected="a positive number of seconds, e.g. stop_time = 10.0")
    if stop <= start:
        raise c.err("stop_time", f"{stop} is not after start_time = {start}",
                    "a stop time greater than start_time")
    h = c.number(data.get("step_size", 0.001), "step_size", positive=True,
                 expected="a positive number of seconds, e.g. step_size = 0.001")
    n = (stop - start) / h
    if abs(n - round(n)) > 1e-6 * max(1.0, n) or round(n) < 1:
        raise c.err("step_size", f"{h} does not divide stop_time - start_time = {stop - start}",
                    "a communication step that divides the simulated interval")
    coupling = c.string(data.get("coupling", "gauss-seidel"), "coupling", TOP_KEYS["coupling"])
    if coupling not in COUPLINGS:
        raise c.err("coupling", f"{_show(coupling)} is not a coupling scheme", TOP_KEYS["coupling"],
                    suggest(coupling, COUPLINGS) or None)
    fmu_dir = c.string(data.get("fmu_dir", DEFAULT_FMU_DIR), "fmu_dir", TOP_KEYS["fmu_dir"])

    fmus = _fmu_instances(c, data)
    conns = _connections(c, data, fmus)
    rec, interval = _record(c, data, fmus)
    metrics = _metrics(c, data, fmus)
    limits = _limits(c, data)
    return Scenario(name=name, description=description, source=source, text=text,
                    stop_time=stop, start_time=start, step_size=h, coupling=coupling,
                    fmu_dir=fmu_dir, fmus=fmus, connections=conns, record=rec,
                    record_interval=interval, metrics=metrics, limits=limits)


def _fmu_instances(c: _Checker, data: dict) -> dict[str, FmuSpec]:
    """[fmus.<name>] tables: file, parameters (range keys expanded), description."""
    raw_fmus = c.table(data.get("fmus", {}), "fmus", TOP_KEYS["fmus"])
    if not raw_fmus:
        raise c.err("fmus", "no FMU declared", "at least one [fmus.<name>] table with file = ...")
    fmus: dict[str, FmuSpec] = {}
    for fname, spec in raw_fmus.items():
        key = f"fmus.{fname}"
        if not _FMU_NAME.match(fname):
            raise c.err(key, f"instance name {fname!r} is not an identifier",
                        "letters, digits and underscores, not starting with a digit")
        spec = c.table(spec, key, "a table with file = ...")
        c.keys(spec, FMU_KEYS, key + ".")
        if "file" not in spec:
            raise c.err(key + ".file", "missing", 'an FMU file name, e.g. file = "Sensors.fmu"')
        file = c.string(spec["file"], key + ".file", "an FMU file name")
        params: dict[str, Any] = {}
        pkeys: dict[str, str] = {}
        raw_p = c.table(spec.get("parameters", {}), key + ".parameters",
                        'a table such as { "m[9]" = 0.186 }')
        for pname, val in raw_p.items():
            pkey = f'{key}.parameters."{pname}"'
            try:
                names = expand_name(pname)
            except ValueError as e:
                raise c.err(pkey, str(e), "a variable name such as q0[1] or q0[1..9]") from None
            if _RANGE.search(pname):
                if not isinstance(val, list) or len(val) != len(names):
                    raise c.err(pkey, f"{_show(val)} is {_typename(val)}"
                                + (f" of {len(val)} values" if isinstance(val, list) else ""),
                                f"an array of {len(names)} values")
                vals = val
            else:
                if isinstance(val, (list, dict)):
                    raise c.err(pkey, f"{_show(val)} is {_typename(val)}",
                                f'a single value (write "{pname}[1..n]" = [...] for a vector)')
                vals = [val]
            for nm, v in zip(names, vals):
                if isinstance(v, (list, dict)) or (isinstance(v, float) and not math.isfinite(v)):
                    raise c.err(pkey, f"{_show(v)} is {_typename(v)}",
                                "a finite number, a boolean or a string")
                if nm in params:
                    raise c.err(pkey, f"{nm} is set twice (also by {pkeys[nm]})",
                                "each parameter set once")
                params[nm] = v
                pkeys[nm] = pkey
        fmus[fname] = FmuSpec(fname, file, params, pkeys,
                              c.string(spec.get("description", ""), key + ".description"))
    return fmus


def _connections(c: _Checker, data: dict, fmus: dict[str, FmuSpec]) -> list[Connection]:
    """[[connections]]: from an output to an input, ranges of equal length."""
    raw_conns = data.get("connections", [])
    if not isinstance(raw_conns, list):
        raise c.err("connections", f"{_show(raw_conns)} is {_typename(raw_conns)}",
                    TOP_KEYS["connections"])
    conns: list[Connection] = []
    dst_by: dict[tuple[str, str], str] = {}
    for i, rc in enumerate(raw_conns, start=1):
        key = f"connections[{i}]"
        rc = c.table(rc, key, 'a table { from = "a.y", to = "b.u" }')
        c.keys(rc, {"from": "an output", "to": "an input"}, key + ".")
        for k in ("from", "to"):
            if k not in rc:
                raise c.err(f"{key}.{k}", "missing", f'{k} = "<fmu>.<variable>"')
        src = c.refs(rc["from"], f"{key}.from", fmus, '"<fmu>.<output>", e.g. "plant.q[1..9]"')
        dst = c.refs(rc["to"], f"{key}.to", fmus, '"<fmu>.<input>", e.g. "sensors.q[1..9]"')
        if len(src) != len(dst):
            raise c.err(key, f"from has {len(src)} variables, to has {len(dst)}",
                        "ranges of equal length on both sides")
        for s, d in zip(src, dst):
            if s[0] == d[0] and s[1] == d[1]:
                raise c.err(f"{key}.to", f"{d[0]}.{d[1]} is connected to itself",
                            "an input of an FMU")
            if d in dst_by:
                raise c.err(f"{key}.to", f'input "{d[0]}.{d[1]}" is already connected by '
                            f"{dst_by[d]}", "each input connected at most once")
            dst_by[d] = key
            conns.append(Connection(s, d, key))
    return conns


def _record(c: _Checker, data: dict,
            fmus: dict[str, FmuSpec]) -> tuple[list[tuple[tuple[str, str], str]], int]:
    """[record]: the recorded variables (duplicates dropped) and the interval."""
    raw_rec = c.table(data.get("record", {}), "record", TOP_KEYS["record"])
    c.keys(raw_rec, {"variables": "an array of variable names", "interval": "a positive integer"},
           "record.")
    rec: list[tuple[tuple[str, str], str]] = []
    seen = set()
    rv = raw_rec.get("variables", [])
    if not isinstance(rv, list):
        raise c.err("record.variables", f"{_show(rv)} is {_typename(rv)}",
                    'an array such as ["plant.q[1..9]"]')
    for i, spec in enumerate(rv, start=1):
        key = f"record.variables[{i}]"
        for ref in c.refs(spec, key, fmus, '"<fmu>.<variable>", e.g. "plant.q[1..9]"'):
            if ref not in seen:
                seen.add(ref)
                rec.append((ref, key))
    interval = raw_rec.get("interval", 1)
    if isinstance(interval, bool) or not isinstance(interval, int) or interval < 1:
        raise c.err("record.interval", f"{_show(interval)} is {_typename(interval)}"
                    + (" below 1" if isinstance(interval, int) and not isinstance(interval, bool)
                       else ""),
                    "a positive integer: record every k-th communication point")
    return rec, interval


def _metrics(c: _Checker, data: dict, fmus: dict[str, FmuSpec]) -> dict[str, Any]:
    """[metrics]: signals expanded to lists of (fmu, var), settings checked."""
    raw_m = c.table(data.get("metrics", {}), "metrics", TOP_KEYS["metrics"])
    allowed = {k: f"a signal of {n} variable(s)" for k, n in METRIC_SIGNALS.items()}
    allowed.update(METRIC_SETTINGS)
    c.keys(raw_m, allowed, "metrics.")
    metrics: dict[str, Any] = {}
    for k, v in raw_m.items():
        key = f"metrics.{k}"
        if k in METRIC_SIGNALS:
            refs = c.refs(v, key, fmus, f'"<fmu>.<variable>" with {METRIC_SIGNALS[k]} variable(s)')
            if len(refs) != METRIC_SIGNALS[k]:
                raise c.err(key, f"{_show(v)} names {len(refs)} variable(s)",
                            f"{METRIC_SIGNALS[k]} variable(s)")
            metrics[k] = refs
        elif k == "tool_reference":
            if v == "initial":
                metrics[k] = v
            elif isinstance(v, list) and len(v) == 3:
                metrics[k] = [c.number(x, key, expected=METRIC_SETTINGS[k]) for x in v]
            elif isinstance(v, str):
                refs = c.refs(v, key, fmus, METRIC_SETTINGS[k])
                if len(refs) != 3:
                    raise c.err(key, f"{_show(v)} names {len(refs)} variable(s)", "3 variables")
                metrics[k] = refs
            else:
                raise c.err(key, f"{_show(v)} is {_typename(v)}", METRIC_SETTINGS[k])
        elif k == "fade_time_s":
            metrics[k] = c.number(v, key, nonneg=True, expected=METRIC_SETTINGS[k])
        else:
            metrics[k] = c.number(v, key, positive=True, expected=METRIC_SETTINGS[k])
    return metrics


def _limits(c: _Checker, data: dict) -> Limits:
    """[limits]: the limit vectors of Table A.1 unless the scenario gives its own."""
    raw_l = c.table(data.get("limits", {}), "limits", TOP_KEYS["limits"])
    c.keys(raw_l, {k: f"{n} numbers" for k, n in LIMIT_KEYS.items()}, "limits.")
    lim = {}
    for k, v in raw_l.items():
        n_exp = LIMIT_KEYS[k]
        if not isinstance(v, list) or len(v) != n_exp:
            raise c.err(f"limits.{k}", f"{_show(v)} is {_typename(v)}",
                        f"an array of {n_exp} positive numbers")
        lim[k] = tuple(c.number(x, f"limits.{k}", positive=True,
                                expected=f"an array of {n_exp} positive numbers") for x in v)
    return Limits(**lim, source="scenario [limits]" if lim else Limits().source)
