"""The reference of every FMU's variables (docs/fmu-variables.md), generated from the built
FMUs' modelDescription.xml so it cannot go stale: ``cosim docs`` writes it,
``cosim docs --check`` (and tests/cli/test_docs.py) fails when the committed file differs.

Indexed variables with the same causality, variability, type and unit are shown as one row
(``q_meas[1..9]``, ``com[1..9,1..3]``) with their start values as a list.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

CAUSALITY_ORDER = ["parameter", "calculatedParameter", "input", "output", "local"]
HEADER = """# FMU variables

Every variable of every FMU the project builds, read from the FMUs' `modelDescription.xml`.
**Generated** by `cosim docs` from `{fmu_dir}/` (do not edit by hand; `cosim docs --check`
and `tests/cli/test_docs.py` fail when this file and the FMUs disagree). Units are SI
(`rad`, `rad/s`, `N.m`, `m`, ...); `start` is the default value (a list for an indexed row).
Parameters are set in a scenario's `parameters = {{ ... }}`, inputs and outputs are connected
in `[[connections]]` (see [scenarios.md](scenarios.md)); indexed rows such as `q[1..9]`
can be written the same way there. These are the FMI 2.0 FMUs; the FMI 3.0 builds
(`cosim build --fmi 3`, `build/fmus3`) have the same variables, with complete vector and
matrix families as FMI 3 arrays (`q`, `com`), and scenarios use the names below for both
([fmi3.md](fmi3.md)).

| FMU | what it is | interfaces | variables |
| --- | --- | --- | --- |
"""


def _fmt(v) -> str:
    if v is None:
        return ""
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    return f"{x:.6g}"


def _split(name: str):
    m = re.fullmatch(r"(.*)\[([\d,]+)\]", name)
    if not m:
        return name, None
    return m[1], tuple(int(i) for i in m[2].split(","))


def _range_text(base: str, idx: list[tuple[int, ...]]) -> str:
    dims = list(zip(*idx))
    parts = []
    for d in dims:
        lo, hi = min(d), max(d)
        parts.append(str(lo) if lo == hi else f"{lo}..{hi}")
    return f"{base}[{','.join(parts)}]"


def _common_description(ds: list[str]) -> str:
    """One description for a group: the words that vary shown as ``first..last``
    ("measured joint angle 1..9", "centre of mass of body 1..9, x..z in DH frame 1..9")."""
    if len(set(ds)) == 1:
        return ds[0]
    toks = [re.split(r"(\W+)", d) for d in ds]
    if len({len(t) for t in toks}) != 1:
        return ds[0] + " (and so on)"
    out = []
    for col in zip(*toks):
        out.append(col[0] if len(set(col)) == 1 else f"{col[0]}..{col[-1]}")
    return "".join(out)


def _unit(v) -> str:
    if getattr(v, "unit", None):
        return v.unit
    dt = getattr(v, "declaredType", None)
    return getattr(dt, "unit", None) or ""


def _rows(md) -> list[list[str]]:
    """One row per variable or per group of indexed variables."""
    variables = [v for v in md.modelVariables if v.causality != "independent"]
    order = {c: i for i, c in enumerate(CAUSALITY_ORDER)}
    variables.sort(key=lambda v: order.get(v.causality, len(order)))  # stable: md order within
    groups: dict[tuple, list] = {}  # by (base, causality, ...), in order of first appearance
    for v in variables:
        base, idx = _split(v.name)
        key = (base if idx is not None else v.name, v.causality, v.variability, v.type,
               _unit(v), idx is not None)
        groups.setdefault(key, []).append(v)
    split: list[tuple[tuple, list]] = []

    def complete(vs) -> bool:
        idx = [_split(v.name)[1] for v in vs]
        if len({len(i) for i in idx}) != 1:
            return False
        full = 1
        for d in zip(*idx):
            full *= max(d) - min(d) + 1
        return full == len(vs)

    for key, vs in groups.items():
        if not key[-1] or complete(vs):
            split.append((key, vs))
            continue
        by_first: dict[int, list] = {}  # holes (e.g. structural zeros left out): per row
        for v in vs:
            by_first.setdefault(_split(v.name)[1][0], []).append(v)
        for sub in by_first.values():
            if complete(sub):
                split.append((key, sub))
            else:
                split += [(key, [v]) for v in sub]
    rows = []
    for (base, causality, variability, vtype, unit, indexed), vs in split:
        if indexed and len(vs) > 1:
            name = _range_text(base, [_split(v.name)[1] for v in vs])
            starts = [_fmt(v.start) for v in vs]
            start = starts[0] if len(set(starts)) == 1 else "[" + ", ".join(starts) + "]"
            if start and len(set(starts)) == 1:
                start += " (each)"
            desc = _common_description([v.description or "" for v in vs])
        else:
            v = vs[0]
            name, start, desc = v.name, _fmt(v.start), v.description or ""
        rows.append([f"`{name}`", causality, variability, vtype, unit, start,
                     desc.replace("|", "\\|")])
    return rows


def render(fmu_dir: str | Path, shown_dir: str | None = None) -> str:
    """The markdown reference of every ``*.fmu`` in ``fmu_dir``."""
    from fmpy import read_model_description

    fmu_dir = Path(fmu_dir)
    paths = sorted(fmu_dir.glob("*.fmu"))
    if not paths:
        raise FileNotFoundError(f"no FMUs in {fmu_dir} (run `cosim build` first)")
    mds = [(p, read_model_description(str(p))) for p in paths]
    out = [HEADER.format(fmu_dir=shown_dir or fmu_dir)]
    for p, md in mds:
        kinds = [k for k, on in (("Co-Simulation", md.coSimulation),
                                 ("Model Exchange", md.modelExchange)) if on]
        n = sum(1 for v in md.modelVariables if v.causality != "independent")
        anchor = p.stem.lower()
        out.append(f"| [{p.stem}](#{anchor}) | {md.description or ''} | {', '.join(kinds)} | {n} |\n")
    for p, md in mds:
        out.append(f"\n## {p.stem}\n\n{md.description or ''}\n\n")
        out.append(f"FMI {md.fmiVersion}; model `{md.modelName}`; "
                   f"{'co-simulation step ' + _fmt(md.defaultExperiment.stepSize) + ' s' if md.defaultExperiment and md.defaultExperiment.stepSize else 'no default step'}.\n\n")
        out.append("| name | causality | variability | type | unit | start | description |\n")
        out.append("| --- | --- | --- | --- | --- | --- | --- |\n")
        for r in _rows(md):
            out.append("| " + " | ".join(r) + " |\n")
    return "".join(out)


def write(fmu_dir: str | Path, out: str | Path, *, check: bool = False,
          shown_dir: str | None = None) -> tuple[bool, str]:
    """Write (or with ``check`` only compare) the reference; returns (up to date, text)."""
    text = render(fmu_dir, shown_dir)
    out = Path(out)
    same = out.is_file() and out.read_text() == text
    if not check and not same:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.name + ".tmp")
        tmp.write_text(text)
        os.replace(tmp, out)
    return same, text
