"""Scenario files: find, parse, check against the schema, resolve against the FMUs.

The file formats (scenario, system, parameter set: every key, with examples) are described
in ``docs/scenarios.md``. In short: a **system** (``cosim/systems/<name>.toml``) declares a
closed loop once (FMU instances with default parameters, connections, record, metrics,
limits); a **scenario** (``cosim/scenarios/<name>.toml``) names a system with
``system = "sip-loop"`` and states only what differs (stop time, parameter overrides and
parameter sets, component swaps, removed or inserted components); a **parameter set**
(``cosim/systems/parameters/<name>.toml``) is a named table of values for one instance. A
scenario without ``system`` declares everything itself.

Checking happens in two stages so that every mistake names the file (scenario, system or
parameter set), the key and what was expected: :func:`load_scenario` composes the layers and
checks the schema without touching FMUs (types, unknown keys with suggestions, unknown FMU
instance names, ranges, inputs connected twice), :func:`resolve` reads the
modelDescription.xml of every FMU and checks files (with the `cosim build` hint), variables
(close matches suggested), causality, types, settable parameters and algebraic loops. The
schema and the composition live in :mod:`cosim.scenario_schema`, the resolving in
:mod:`cosim.resolve`; this module finds and loads the files and is the import path for all
of it.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from .resolve import (BUILD_HINT, AlgebraicLoopError, ModelInfo, ResolvedScenario, read_model,
                      resolve, settable)
from .scenario_schema import (COUPLINGS, DEFAULT_FMU_DIR, FMU_KEYS, METRIC_SETTINGS,
                              METRIC_SIGNALS, PARAMETER_SET_DIR, SCENARIO_DIR, SIGNAL_SETTINGS,
                              SYSTEM_DIR,
                              SYSTEM_KEYS, TOP_KEYS, Connection, FmuSpec, Scenario, ScenarioError,
                              expand_name, metric_refs, scenario_from_dict, split_ref, suggest)

__all__ = [
    "BUILD_HINT", "COUPLINGS", "DEFAULT_FMU_DIR", "FMU_KEYS", "METRIC_SETTINGS", "METRIC_SIGNALS",
    "PARAMETER_SET_DIR", "SCENARIO_DIR", "SIGNAL_SETTINGS", "SYSTEM_DIR", "SYSTEM_KEYS", "TOP_KEYS",
    "AlgebraicLoopError", "Connection", "FmuSpec", "ModelInfo", "ResolvedScenario", "Scenario",
    "ScenarioError", "expand_name", "list_parameter_sets", "list_scenarios", "list_systems",
    "load_scenario", "metric_refs", "parse_scenario", "read_model", "resolve", "scenario_from_dict",
    "scenario_path", "settable", "split_ref", "suggest",
]



def scenario_path(path_or_name: str | Path) -> Path:
    """A file path, or a name from ``cosim/scenarios/<name>.toml``."""
    p = Path(path_or_name)
    if p.is_file():
        return p
    if p.suffix == ".toml" or len(p.parts) > 1:
        raise ScenarioError(str(p), "(file)", "no such file", "a scenario TOML file or the name "
                            "of a shipped scenario: " + ", ".join(n for n, _ in list_scenarios()))
    cand = SCENARIO_DIR / f"{path_or_name}.toml"
    if cand.is_file():
        return cand
    names = [n for n, _ in list_scenarios()]
    raise ScenarioError(str(path_or_name), "(name)", "no such scenario",
                        "one of " + ", ".join(names), suggest(str(path_or_name), names) or None)


def list_scenarios() -> list[tuple[str, str]]:
    """(name, description) of every shipped scenario, sorted by file name."""
    return _described(SCENARIO_DIR)


def list_systems() -> list[tuple[str, str]]:
    """(name, description) of every shipped system (``cosim/systems/<name>.toml``)."""
    return _described(SYSTEM_DIR)


def list_parameter_sets() -> list[tuple[str, str]]:
    """(name, description) of every shipped parameter set (``cosim/systems/parameters/``)."""
    return _described(PARAMETER_SET_DIR)


def _described(folder: Path) -> list[tuple[str, str]]:
    out = []
    for f in sorted(folder.glob("*.toml")):
        try:
            data = tomllib.loads(f.read_text())
            desc = data.get("description", "")
            out.append((f.stem, desc if isinstance(desc, str) else ""))
        except (OSError, tomllib.TOMLDecodeError) as e:
            out.append((f.stem, f"(unreadable: {e})"))
    return out


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Parse and schema-check a scenario file (or shipped scenario name, or an SSP package);
    no FMU is opened."""
    path = scenario_path(path_or_name)
    if path.suffix.lower() == ".ssp":  # an SSP package (cosim export --ssp), read back
        from .export.ssp import load_ssp

        return load_ssp(path)
    text = path.read_text()
    return parse_scenario(text, source=str(path), default_name=path.stem)


def parse_scenario(text: str, source: str = "<string>", default_name: str = "scenario") -> Scenario:
    """Parse and schema-check scenario TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(source, "(syntax)", f"not valid TOML: {e}") from None
    return scenario_from_dict(data, source=source, text=text, default_name=default_name)

