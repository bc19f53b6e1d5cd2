"""Run a scenario and write its results folder; list and compare scenarios.

The Python API the ``cosim`` command line calls::

    run_scenario(path_or_name, out_dir=None, quiet=False, coupling=None) -> RunResult
    list_scenarios() -> [(name, description), ...]
    compare(names) -> table string

A results folder holds ``scenario.toml`` (the file as written), ``scenario.resolved.json``
(everything the run used: expanded connections, FMU paths, hashes and GUIDs, the exchange
order, versions), ``timeseries.csv`` (header ``name [unit]``), ``metrics.json``, the PNG
plots of :mod:`cosim.plots` and ``fmu_log.txt`` when an FMU logged something.

Folders appear atomically: everything is written into a hidden sibling folder that is
renamed at the end. A run that fails after the FMUs were opened leaves a folder with an
``INCOMPLETE`` file (the error), the data recorded so far as ``timeseries.partial.csv``
and no ``metrics.json``; a scenario that does not load leaves nothing.
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import shutil
import time
import traceback
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from .master import FmuError, Master, SimulationResult
from .metrics import compute_metrics, format_table
from .scenario import Scenario, load_scenario, resolve
from .scenario import list_scenarios as _list_scenarios

RESULT_MARKERS = ("metrics.json", "INCOMPLETE", "scenario.resolved.json")


@dataclass
class RunResult:
    scenario: Scenario
    out_dir: Path
    metrics: dict
    series: SimulationResult
    files: list[Path]


def list_scenarios() -> list[tuple[str, str]]:
    """(name, description) of the scenarios shipped in ``cosim/scenarios``."""
    return _list_scenarios()


# ------------------------------------------------------------------ file writing


def _write_text(path: Path, text: str) -> Path:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def write_csv(path: Path, res: SimulationResult) -> Path:
    """Time series with a header row of ``name [unit]`` (``[-]`` when unitless)."""
    header = io.StringIO()
    csv.writer(header, lineterminator="\n").writerow(
        ["time [s]"] + [f"{n} [{u or '-'}]" for n, u in zip(res.names, res.units)])
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(header.getvalue())
        data = np.column_stack([res.time, res.values]) if res.values.size or res.time.size \
            else np.zeros((0, 1 + len(res.names)))
        np.savetxt(f, data, fmt="%.12g", delimiter=",")
    os.replace(tmp, path)
    return path


def read_csv(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, str]]:
    """(time, {name: values}, {name: unit}) from a ``timeseries.csv``."""
    with open(path) as f:
        header = next(csv.reader(f))
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    names, units = [], {}
    for h in header:
        n, _, u = h.rpartition(" [")
        names.append(n)
        units[n] = u.rstrip("]")
    series = {n: data[:, j] for j, n in enumerate(names)}
    units.pop("time", None)
    return series.pop("time"), series, units


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o).__name__)


def _dump(obj) -> str:
    return json.dumps(obj, indent=1, default=_json_default, allow_nan=False) + "\n"


def _is_results_dir(p: Path) -> bool:
    return any((p / m).exists() for m in RESULT_MARKERS)


def _check_target(out_dir: Path) -> None:
    if out_dir.exists() and (not out_dir.is_dir() or (any(out_dir.iterdir())
                                                      and not _is_results_dir(out_dir))):
        raise FileExistsError(f"{out_dir} exists and is not a cosim results folder; "
                              "choose another --out or remove it")


def _publish(tmp: Path, out_dir: Path) -> None:
    """Rename ``tmp`` to ``out_dir``, replacing an earlier results folder there."""
    old = None
    if out_dir.exists():
        old = out_dir.with_name(f".{out_dir.name}.old-{os.getpid()}-{time.time_ns()}")
        os.replace(out_dir, old)
    os.replace(tmp, out_dir)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("fmpy", "numpy", "sip-cosim"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def _log_text(res: SimulationResult | None) -> str:
    if res is None or not res.log:
        return ""
    names = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]
    return "".join(f"{fmu} [{names[s] if 0 <= s < 6 else s}] {cat}: {msg}\n"
                   for fmu, s, cat, msg in res.log)


# ------------------------------------------------------------------ running


def default_out_dir(scenario: Scenario, coupling: str | None = None,
                    root: str | Path = "results") -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    tag = f"-{coupling}" if coupling and coupling != scenario.coupling else ""
    base = Path(root) / f"{scenario.name}{tag}-{stamp}"
    p, i = base, 1
    while p.exists():
        i += 1
        p = base.with_name(f"{base.name}-{i}")
    return p


def run_scenario(path_or_name: str | Path, out_dir: str | Path | None = None, quiet: bool = False,
                 coupling: str | None = None, *, fmu_dir: str | Path | None = None,
                 plots: bool = True, stop_time: float | None = None,
                 results_root: str | Path = "results", fast: bool = True) -> RunResult:
    """Load, check, run one scenario and write its results folder.

    ``path_or_name``: a TOML file or the name of a shipped scenario. ``out_dir``: the results
    folder (default ``results/<name>-<timestamp>``; an existing results folder there is
    replaced). ``coupling`` overrides the scenario's (``"gauss-seidel"`` or ``"jacobi"``),
    ``fmu_dir`` its FMU folder, ``stop_time`` its stop time; ``fast=False`` runs the Python
    reference loop instead of the C stepping kernel (same results bit for bit). Raises
    :class:`~cosim.scenario.ScenarioError` (nothing written) or
    :class:`~cosim.master.FmuError` (``e.out_dir`` is the folder marked INCOMPLETE).
    """
    scenario = load_scenario(path_or_name)
    if stop_time is not None:
        from dataclasses import replace

        n = (stop_time - scenario.start_time) / scenario.step_size
        if stop_time <= scenario.start_time or abs(n - round(n)) > 1e-6 * max(1.0, n):
            raise scenario.error("stop_time", f"override {stop_time} does not fit",
                                 "a stop time after start_time on the communication grid")
        scenario = replace(scenario, stop_time=float(stop_time))
    resolved = resolve(scenario, fmu_dir=fmu_dir)
    master = Master(resolved, coupling=coupling, quiet=quiet, fast=fast)  # plan errors before any file
    out = Path(out_dir) if out_dir is not None else default_out_dir(scenario, coupling,
                                                                   results_root)
    _check_target(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}-{time.time_ns()}")
    tmp.mkdir()
    files: list[Path] = []
    res: SimulationResult | None = None
    started = datetime.now().isoformat(timespec="seconds")
    worker = None
    try:
        if plots:  # a forked child: imports matplotlib during the simulation, draws during the CSV
            from . import plot_worker

            worker = plot_worker.get()
        if scenario.text:
            files.append(_write_text(tmp / "scenario.toml", scenario.text))
        info = resolved.to_dict()
        info["run"] = {"coupling": master.coupling, "started": started, "exchange": master_plan(master),
                       "versions": _versions()}
        files.append(_write_text(tmp / "scenario.resolved.json", _dump(info)))
        res = master.run()
        metrics = compute_metrics(res.as_dict(), res.time, scenario.metrics, scenario.limits,
                                  scenario=scenario.name, coupling=master.coupling,
                                  wall_seconds=res.wall_seconds, steps=res.steps)
        metrics["init_seconds"] = round(res.init_seconds, 4)
        metrics["loop_seconds"] = round(res.loop_seconds, 4)
        metrics["us_per_step"] = round(res.loop_seconds / max(res.steps, 1) * 1e6, 2)
        if worker is not None:
            worker.submit(tmp, res.time, res.as_dict(), scenario.metrics, scenario.limits,
                          title=scenario.name, t_switch=metrics.get("switch_time_s"))
        files.append(write_csv(tmp / "timeseries.csv", res))
        if res.log:
            files.append(_write_text(tmp / "fmu_log.txt", _log_text(res)))
        if worker is not None:
            files += worker.result()
            worker.close()
        files.append(_write_text(tmp / "metrics.json", _dump(metrics)))  # last: marks complete
    except BaseException as e:
        if worker is not None:
            worker.close(kill=True)
        partial = getattr(e, "partial", None) or res
        try:
            if partial is not None and partial.time.size:
                write_csv(tmp / "timeseries.partial.csv", partial)
            if partial is not None and partial.log:
                _write_text(tmp / "fmu_log.txt", _log_text(partial))
            (tmp / "metrics.json").unlink(missing_ok=True)
            _write_text(tmp / "INCOMPLETE",
                        f"run failed at {datetime.now().isoformat(timespec='seconds')}\n\n{e}\n\n"
                        + "".join(traceback.format_exception(e)))
            _publish(tmp, out)
            if isinstance(e, FmuError):
                e.out_dir = out
            else:
                try:
                    e.add_note(f"incomplete results in {out}")
                except AttributeError:
                    pass
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    _publish(tmp, out)
    files = [out / f.name for f in files]
    return RunResult(scenario, out, metrics, res, files)


def master_plan(master: Master) -> list[str]:
    """The exchange order, one line per batched call (before instantiation)."""
    from .graph import compress

    lines = []
    for fmu, kind, names in master.plan:
        lines.append(f"{fmu}: {kind} {', '.join(compress(names))}")
    if master.coupling == "jacobi":
        lines.append("jacobi: from t_1 on, all gets first, then all sets")
    return lines


# ------------------------------------------------------------------ comparing


def compare_metrics(names: list[str], *, quiet: bool = True, coupling: str | None = None,
                    fmu_dir: str | Path | None = None, results_root: str | Path = "results",
                    plots: bool = False) -> list[dict]:
    """Metrics of each entry: a results folder (its metrics.json) or a scenario (run now)."""
    out = []
    for n in names:
        p = Path(n)
        if p.is_dir() and (p / "metrics.json").is_file():
            out.append(json.loads((p / "metrics.json").read_text()))
        else:
            r = run_scenario(n, quiet=quiet, coupling=coupling, fmu_dir=fmu_dir, plots=plots,
                             results_root=results_root)
            out.append(r.metrics)
    return out


def compare(names: list[str], **kw) -> str:
    """Run (or read) several scenarios and return one table, a column per scenario."""
    ms = compare_metrics(names, **kw)
    labels = [m.get("scenario") or str(n) for m, n in zip(ms, names)]
    if len(set(labels)) < len(labels):  # the same scenario twice: tell the runs apart
        labels = [f"{lab} ({m.get('coupling')})" for lab, m in zip(labels, ms)]
    if len(set(labels)) < len(labels):
        labels = [f"{lab} #{i + 1}" for i, lab in enumerate(labels)]
    return format_table(ms, labels)
