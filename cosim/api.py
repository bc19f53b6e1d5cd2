"""The Python API of the co-simulation (what ``cosim run/list/compare`` call).

    from cosim.api import run_scenario, list_scenarios, compare

- ``run_scenario(path_or_name, out_dir=None, quiet=False, coupling=None, *, fmu_dir=None,
  plots=True, stop_time=None, force=False) -> RunResult`` (``.metrics``, ``.out_dir``,
  ``.series``); an existing non-empty ``out_dir`` is refused unless ``force``;
- ``list_scenarios() -> [(name, description), ...]``;
- ``compare(names) -> str``: one table, a column per scenario name, scenario file or results
  folder (``compare_metrics`` returns the metrics dicts instead).

Errors: :class:`ScenarioError` (the file, the key and what was expected; nothing written),
:class:`AlgebraicLoopError` (a ScenarioError naming FMUs and variables), :class:`FmuError`
(the FMU, the call, the time and its log; ``e.out_dir`` is the results folder marked
INCOMPLETE), :class:`~cosim.results.OutDirError` (the results folder exists, is being written
by another run, or cannot be created; nothing written). ``KeyboardInterrupt`` leaves a folder
marked INCOMPLETE too (``e.out_dir``).
"""

from .master import FmuError, Master, SimulationResult, simulate
from .metrics import compute_metrics, format_table
from .results import RunResult, compare, compare_metrics, list_scenarios, read_csv, run_scenario
from .scenario import (AlgebraicLoopError, Scenario, ScenarioError, load_scenario,
                       parse_scenario, resolve)

__all__ = [
    "DEFAULT_SCENARIO",
    "AlgebraicLoopError", "FmuError", "Master", "RunResult", "Scenario", "ScenarioError",
    "SimulationResult", "compare", "compare_metrics", "compute_metrics", "format_table",
    "list_scenarios", "load_scenario", "parse_scenario", "read_csv", "resolve", "run_scenario",
    "simulate",
]
DEFAULT_SCENARIO = "thesis-stabilization"  # what `cosim run` runs without an argument
