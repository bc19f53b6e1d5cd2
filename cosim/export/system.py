"""The scenario with some of its components replaced by their fused FMU.

Connections inside the fused set disappear, connections that cross it go to the fused FMU's
prefixed variables (``plant.q[1] -> sensors.q[1]`` becomes ``plant.q[1] ->
controller.sensors.q[1]``); recorded variables, metric signals and parameter values of the
fused components are renamed the same way. The result is an ordinary
:class:`~cosim.scenario.Scenario`: the master runs it, the SSP export writes it.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from ..scenario import METRIC_SIGNALS, SIGNAL_SETTINGS, Connection, FmuSpec, Scenario
from ..scenario_schema import _is_refs
from .common import ExportError


def fused_system(s: Scenario, fused_file: Path | str, members: list[str],
                 name: str = "controller") -> Scenario:
    """``s`` with the components ``members`` replaced by the instance ``name`` of
    ``fused_file`` (an FMU made by :func:`cosim.export.fused.build_fused` from them)."""
    inside = set(members)
    if name in s.fmus and name not in inside:
        raise ExportError(f"{s.source}: the fused component's name {name!r} is already a "
                          "component of the scenario")

    def ref(r: tuple[str, str]) -> tuple[str, str]:
        return (name, f"{r[0]}.{r[1]}") if r[0] in inside else r

    fmus: dict[str, FmuSpec] = {}
    for n, spec in s.fmus.items():
        if n not in inside:
            fmus[n] = spec
        elif name not in fmus:
            params, keys = {}, {}
            for m in members:  # the scenario's values, already the fused FMU's start values
                for p, v in s.fmus[m].parameters.items():
                    params[f"{m}.{p}"] = v
                    keys[f"{m}.{p}"] = s.fmus[m].parameter_keys.get(p, f"fmus.{m}.parameters")
            fmus[name] = FmuSpec(name, str(Path(fused_file).resolve()), params, keys,
                                 f"{', '.join(members)} fused (cosim export --fmu)")
    conns = [Connection(ref(c.src), ref(c.dst), c.key) for c in s.connections
             if not (c.src[0] in inside and c.dst[0] in inside)]
    metrics = {k: ([ref(r) for r in v] if (k in METRIC_SIGNALS or k in SIGNAL_SETTINGS)
                   and _is_refs(v) else v) for k, v in s.metrics.items()}
    return replace(s, name=f"{s.name}-fused", fmus=fmus, connections=conns,
                   record=[(ref(r), k) for r, k in s.record], metrics=metrics)
