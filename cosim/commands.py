"""Implementations of the ``cosim`` subcommands (kept out of cli.py so --help stays fast)."""

from __future__ import annotations

import sys
from pathlib import Path


PROJECT_FMU_DIR = Path("build/fmus")  # where `cosim build` puts the project's FMUs


def _prepare(names: str | list[str], fmu_dir_arg: str | None, quiet: bool, prog: str):
    """Check the scenario(s) (no FMU opened), then build, in one report, the project FMUs they
    take from build/fmus; nothing when every FMU is given elsewhere. Returns
    ``(fmu_dir or None, exit code or None)``."""
    from .api import ScenarioError, load_scenario

    needed: dict[str, None] = {}
    for name in [names] if isinstance(names, str) else names:
        try:
            scenario = load_scenario(name)
        except ScenarioError as e:
            print(f"{prog}: {e}", file=sys.stderr)
            return None, 2
        needed.update(dict.fromkeys(project_fmus_needed(scenario, fmu_dir_arg)))
    if needed:
        rc = build(str(PROJECT_FMU_DIR), quiet=quiet, names=list(needed), prog=prog)
        if rc:
            return None, rc
    elif not quiet:
        which = "the scenario takes" if isinstance(names, str) or len(names) == 1 else "the scenarios take"
        print(f"{prog}: no project FMU to build ({which} none from {PROJECT_FMU_DIR})")
    return (Path(fmu_dir_arg) if fmu_dir_arg is not None else None), None


def project_fmus_needed(scenario, fmu_dir: str | None = None) -> list[str]:
    """The project FMUs (``cosim build`` names) that ``scenario`` takes from ./build/fmus, in
    its order: an FMU file given by another path, or not one of the project's, needs no build."""
    from fmu_build.build import FMU_NAMES

    base = Path(fmu_dir if fmu_dir is not None else scenario.fmu_dir)
    project = PROJECT_FMU_DIR.resolve()
    out = []
    for spec in scenario.fmus.values():
        p = Path(spec.file) if Path(spec.file).is_absolute() else base / spec.file
        if p.suffix == ".fmu" and p.stem in FMU_NAMES and p.parent.resolve() == project:
            out.append(p.stem)
    return list(dict.fromkeys(out))


def run(args) -> int:
    """``cosim run``: check the scenario, build what is missing, run, write the results folder."""
    if args.no_plots:
        return _run(args)
    from . import plot_worker

    plot_worker.prefork()  # first thing: the child imports matplotlib while this process works
    try:
        return _run(args)
    finally:
        plot_worker.discard()  # not used (the run failed before plotting): stop it


def _run(args) -> int:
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

    to_run = [n for n in names if not (Path(n) / "metrics.json").is_file()]  # not results folders
    if to_run:  # one build report for every scenario
        _, rc = _prepare(to_run, fmu_dir, quiet or json_out, "cosim compare")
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


def build(out: str, *, force: bool = False, quiet: bool = False, names: list[str] | None = None,
          prog: str = "cosim build") -> int:
    """Build the project's FMUs ``names`` (default: all) into ``out``: one line per FMU, "up to
    date" or "rebuilt (reason)", and which swing-up trajectory was used."""
    from fmu_build.build import build_report

    try:
        build_report(Path(out), force=force, progress=None if quiet else print, names=names)
    except Exception as e:  # a failed build names the FMU and the compiler error
        print(f"{prog}: {e}", file=sys.stderr)
        return 1
    return 0


def validate(fmus: list[str]) -> int:
    """One line per problem of each FMU (or "ok"); an unreadable, damaged or crashing FMU is
    reported and the next one is still checked."""
    from fmu_build.files import FmuArchiveError, check_fmu_archive
    from fmu_build.validate import validate_fmu

    bad = 0
    for f in fmus:
        if not Path(f).is_file():
            print(f"{f}: no such file (run `cosim build` to create the project's FMUs)")
            bad += 1
            continue
        try:
            check_fmu_archive(f)
        except FmuArchiveError as e:  # already one line naming the file
            print(e)
            bad += 1
            continue
        try:
            problems = validate_fmu(f)
        except Exception as e:  # noqa: BLE001 - a crash of one FMU must not stop the others
            problems = [f"validation failed: {type(e).__name__}: {e}"]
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
