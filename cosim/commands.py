"""Implementations of the ``cosim`` subcommands (kept out of cli.py so --help stays fast)."""

from __future__ import annotations

import sys
from pathlib import Path


def _prepare(name: str, fmu_dir_arg: str | None, quiet: bool, prog: str):
    """Check the scenario (no FMU opened), then build the project's FMUs when the scenario uses
    the project's folder. Returns ``(fmu_dir or None, exit code or None)``."""
    from .api import ScenarioError, load_scenario

    try:
        scenario = load_scenario(name)
    except ScenarioError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return None, 2
    if fmu_dir_arg is not None:
        return Path(fmu_dir_arg), None
    if Path(scenario.fmu_dir) == Path("build/fmus"):  # the project's FMUs: build what changed
        rc = build("build/fmus", quiet=quiet)
        if rc:
            return None, rc
    return None, None  # the scenario's own fmu_dir


def run(args) -> int:
    """``cosim run``: check the scenario, build what is missing, run, write the results folder."""
    import json

    from .api import DEFAULT_SCENARIO, FmuError, ScenarioError, run_scenario

    name = args.scenario or DEFAULT_SCENARIO
    quiet = args.quiet or args.json
    fmu_dir, rc = _prepare(name, args.fmu_dir, quiet, "cosim run")
    if rc is not None:
        return rc
    try:
        result = run_scenario(name, out_dir=args.out, quiet=quiet, coupling=args.coupling,
                              fmu_dir=fmu_dir, plots=not args.no_plots, stop_time=args.stop_time,
                              fast=not args.python_loop)
    except ScenarioError as e:
        print(f"cosim run: {e}", file=sys.stderr)
        return 2
    except FmuError as e:
        print(f"cosim run: {e}", file=sys.stderr)
        if getattr(e, "out_dir", None):
            print(f"cosim run: partial results in {e.out_dir} (marked INCOMPLETE)", file=sys.stderr)
        return 1
    except OSError as e:  # e.g. --out names a folder that is not a results folder
        print(f"cosim run: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result.metrics, default=float))
    else:
        from .metrics import format_table

        print(format_table([result.metrics]))
        print(f"results: {result.out_dir}")
    return 0


def list_() -> int:
    from .api import DEFAULT_SCENARIO, list_scenarios

    for name, description in list_scenarios():
        mark = " (default)" if name == DEFAULT_SCENARIO else ""
        print(f"{name:<28} {description}{mark}")
    return 0


def compare(names: list[str], *, json_out: bool = False, fmu_dir: str | None = None,
            quiet: bool = False) -> int:
    """``cosim compare``: run (or read) each entry, one metrics table; builds like ``cosim run``."""
    import json

    from .api import FmuError, ScenarioError, compare as compare_table, compare_metrics

    for n in names:
        if (Path(n) / "metrics.json").is_file():  # an existing results folder: nothing to run
            continue
        _, rc = _prepare(n, fmu_dir, quiet or json_out, "cosim compare")
        if rc is not None:
            return rc
    try:
        if json_out:
            print(json.dumps(compare_metrics(names, fmu_dir=fmu_dir, quiet=True), default=float))
        else:
            print(compare_table(names, fmu_dir=fmu_dir, quiet=quiet))
    except (ScenarioError, FmuError, OSError) as e:
        print(f"cosim compare: {e}", file=sys.stderr)
        return 1
    return 0


def print_params() -> int:
    from fmu_build.model.parameters import load_parameter_set

    ps = load_parameter_set()
    print(f"parameter set '{ps.name}' (hash {ps.hash()[:16]})")
    for key, source in ps.sources.items():
        print(f"  {key:<12} {source}")
    return 0


def build(out: str | None, *, force: bool = False, quiet: bool = False, source: str = "python") -> int:
    if source == "modelica":  # the second build route (issue 13): plant from modelica/SIPCosim
        from fmu_build.from_modelica import build_from_modelica as build_all

        out = out or "build/fmus-modelica"
    else:
        from fmu_build.build import build_all

        out = out or "build/fmus"
    try:
        paths = build_all(Path(out), force=force, progress=None if quiet else print)
    except Exception as e:  # a failed build names the FMU and the compiler error
        print(f"cosim build: {e}", file=sys.stderr)
        return 1
    if not quiet:
        for p in paths:
            print(p)
    return 0


def validate(fmus: list[str]) -> int:
    from fmu_build.validate import validate_fmu

    bad = 0
    for f in fmus:
        if not Path(f).is_file():
            print(f"{f}: no such file (run `cosim build` to create the project's FMUs)")
            bad += 1
            continue
        problems = validate_fmu(f)
        for pr in problems:
            print(f"{f}: {pr}")
        bad += bool(problems)
        if not problems:
            print(f"{f}: ok")
    return 1 if bad else 0


def bench(names: list[str], *, json_only: bool = False) -> int:
    """Run benchmarks/bench_<name>.py scripts (each prints one JSON object) and merge them."""
    import json
    import subprocess

    here = Path(__file__).resolve().parent.parent / "benchmarks"
    folder = here if here.is_dir() else Path.cwd() / "benchmarks"
    if not folder.is_dir():
        print("cosim bench: no benchmarks/ folder; run it from a source checkout", file=sys.stderr)
        return 2
    scripts = sorted(folder.glob("bench_*.py"))
    if names:
        wanted = {f"bench_{n}.py" for n in names}
        missing = wanted - {s.name for s in scripts}
        if missing:
            print(f"cosim bench: unknown benchmark(s) {sorted(missing)}; have {[s.stem[6:] for s in scripts]}", file=sys.stderr)
            return 2
        scripts = [s for s in scripts if s.name in wanted]
    merged, failed = {}, False
    for script in scripts:
        if not json_only:
            print(f"running {script.name} ...", file=sys.stderr)
        proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True)
        try:
            merged[script.stem[6:]] = json.loads(proc.stdout)
        except json.JSONDecodeError:
            failed = True
            merged[script.stem[6:]] = {"error": f"exit {proc.returncode}", "stderr": proc.stderr[-2000:]}
    print(json.dumps(merged, indent=2))
    return 1 if failed else 0
