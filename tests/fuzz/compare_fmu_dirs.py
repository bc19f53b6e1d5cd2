"""Run scenarios with two FMU folders and compare every recorded series bit for bit.

Shows that a runtime change leaves the numbers of legal use unchanged (issue 14):

    python tests/fuzz/compare_fmu_dirs.py OLD_FMU_DIR NEW_FMU_DIR [SCENARIO ...]

Prints one JSON object: per scenario the number of steps and series, whether the full-precision
arrays are identical (numpy array_equal on the float64 values, not the 12-digit CSV) and, if not,
the largest difference. Exit status 1 if any scenario differs.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from cosim.api import list_scenarios, run_scenario


def compare(old: Path, new: Path, scenarios: list[str]) -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in scenarios:
            runs = [run_scenario(name, Path(tmp) / f"{name}-{k}", quiet=True, fmu_dir=d, plots=False)
                    for k, d in enumerate((old, new))]
            a, b = (r.series for r in runs)
            same = a.names == b.names and np.array_equal(a.time, b.time) and np.array_equal(
                a.values, b.values)
            diff = 0.0 if same or a.values.shape != b.values.shape else float(
                np.nanmax(np.abs(a.values - b.values)))
            out[name] = {"steps": a.steps, "series": len(a.names), "identical": bool(same),
                         "max_abs_difference": diff,
                         "metrics_identical": _strip(runs[0].metrics) == _strip(runs[1].metrics)}
    return out


def _strip(metrics: dict) -> dict:
    """The metrics without the wall-clock figures."""
    timing = {"wall_seconds", "real_time_factor", "init_seconds", "loop_seconds", "us_per_step"}
    return {k: (_strip(v) if isinstance(v, dict) else v) for k, v in metrics.items() if k not in timing}


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__)
        return 2
    old, new = Path(argv[0]), Path(argv[1])
    names = argv[2:] or [n for n, _ in list_scenarios()]
    result = compare(old, new, names)
    print(json.dumps(result, indent=1))
    return 0 if all(r["identical"] and r["metrics_identical"] for r in result.values()) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
