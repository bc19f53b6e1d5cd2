"""Scenario files: parse, check against a schema, resolve against the FMUs.

A scenario is a TOML file; the shipped ones are ``cosim/scenarios/<name>.toml``::

    name = "thesis-stabilization"   # default: the file name
    description = "..."
    start_time = 0.0                # s (default 0)
    stop_time = 10.0                # s, required
    step_size = 0.001               # s, communication step (default 0.001); divides the run
    coupling = "gauss-seidel"       # or "jacobi" (default "gauss-seidel")
    fmu_dir = "build/fmus"          # relative to the working directory (default build/fmus)

    [fmus.plant]                    # one table per FMU instance (name: an identifier)
    file = "SphericalPendulumRobot.fmu"              # in fmu_dir, or an absolute path
    parameters = { "m[9]" = 0.186075, "q0[1..3]" = [0.5, -1.5, -1.5] }
                                    # parameters and input start values; a range key takes
                                    # an array; numbers for Real, integers for Integer,
                                    # true/false for Boolean, strings for String

    [[connections]]                 # from an output to an input; one line per connection,
    from = "plant.q[1..9]"          # vector shorthand a..b on both sides (equal length)
    to = "sensors.q[1..9]"

    [record]
    variables = ["plant.q[1..9]"]   # any variables (default: every output of every FMU);
    interval = 1                    # every k-th communication point (and the last one)

    [metrics]                       # signals (METRIC_SIGNALS) and settings (METRIC_SETTINGS)
    q = "plant.q[1..9]"             # of cosim.metrics; their variables are recorded too
    switch = "supervisor.phase"

    [limits]                        # optional; default thesis Table A.1 (cosim.limits)
    q_deg = [170, 120, 170, 120, 170, 120, 170]

Checking happens in two stages so that every mistake names the file, the key and what was
expected: :func:`load_scenario` checks the schema without touching FMUs (types, unknown
keys with suggestions, unknown FMU instance names, ranges, inputs connected twice),
:func:`resolve` reads the modelDescription.xml of every FMU and checks files (with the
`cosim build` hint), variables (close matches suggested), causality, types, settable
parameters and algebraic loops. The schema lives in :mod:`cosim.scenario_schema`, the
resolving in :mod:`cosim.resolve`; this module finds and loads scenario files and is the
import path for all of it.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from .resolve import (BUILD_HINT, AlgebraicLoopError, ModelInfo, ResolvedScenario, read_model,
                      resolve, settable)
from .scenario_schema import (COUPLINGS, DEFAULT_FMU_DIR, FMU_KEYS, METRIC_SETTINGS,
                              METRIC_SIGNALS, SIGNAL_SETTINGS, TOP_KEYS, Connection, FmuSpec,
                              Scenario, ScenarioError, expand_name, metric_refs,
                              scenario_from_dict, split_ref, suggest)

__all__ = [
    "BUILD_HINT", "COUPLINGS", "DEFAULT_FMU_DIR", "FMU_KEYS", "METRIC_SETTINGS", "METRIC_SIGNALS",
    "SCENARIO_DIR", "SIGNAL_SETTINGS", "TOP_KEYS", "AlgebraicLoopError", "Connection", "FmuSpec",
    "ModelInfo", "ResolvedScenario", "Scenario", "ScenarioError", "expand_name", "list_scenarios",
    "load_scenario", "metric_refs", "parse_scenario", "read_model", "resolve", "scenario_from_dict",
    "scenario_path", "settable", "split_ref", "suggest",
]

SCENARIO_DIR = Path(__file__).parent / "scenarios"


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
    out = []
    for f in sorted(SCENARIO_DIR.glob("*.toml")):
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

