"""Implementations of the ``cosim`` subcommands (kept out of cli.py so --help stays fast)."""

from __future__ import annotations

import sys
from pathlib import Path


PROJECT_FMU_DIR = Path("build/fmus")  # where `cosim build` puts the project's FMUs
PROJECT_FMU3_DIR = Path("build/fmus3")  # and `cosim build --fmi 3`
PROJECT_FMU3C_DIR = Path("build/fmus3-clocked")  # and `cosim build --fmi 3 --clocks`


def _prepare(names: str | list[str], fmu_dir_arg: str | None, quiet: bool, prog: str,
             json_out: bool = False):
    """Check the scenario(s) (no FMU opened), then build, in one report, the project FMUs they
    take from build/fmus; nothing when every FMU is given elsewhere. Returns
    ``(fmu_dir or None, exit code or None)``."""
    from .api import ScenarioError, load_scenario
    from .errors import report

    needed: dict[str, None] = {}
    needed3: dict[str, None] = {}
    needed3c: dict[str, None] = {}
    for name in names if isinstance(names, list) else [names]:
        try:
            scenario = name if not isinstance(name, (str, Path)) else load_scenario(name)
        except ScenarioError as e:
            report(prog, e, json_out)
            return None, 2
        needed.update(dict.fromkeys(project_fmus_needed(scenario, fmu_dir_arg)))
        needed3.update(dict.fromkeys(project_fmus_needed(scenario, fmu_dir_arg, PROJECT_FMU3_DIR)))
        needed3c.update(dict.fromkeys(project_fmus_needed(scenario, fmu_dir_arg, PROJECT_FMU3C_DIR)))
    if needed3c:  # the clocked FMI 3.0 builds (`cosim run --fmi 3 --clocks`)
        rc = build_reported(PROJECT_FMU3C_DIR, json_out, quiet=quiet, names=list(needed3c),
                            prog=prog, fmi_version=3, clocks=True)
        if rc:
            return None, rc
    if needed3:  # the FMI 3.0 builds (`cosim run --fmi 3`)
        rc = build_reported(PROJECT_FMU3_DIR, json_out, quiet=quiet, names=list(needed3),
                            prog=prog, fmi_version=3)
        if rc:
            return None, rc
    if needed:
        rc = build_reported(PROJECT_FMU_DIR, json_out, quiet=quiet, names=list(needed), prog=prog)
        if rc:
            return None, rc
    elif not quiet and not needed3 and not needed3c:
        which = "the scenario takes" if not isinstance(names, list) or len(names) == 1 else "the scenarios take"
        print(f"{prog}: no project FMU to build ({which} none from {PROJECT_FMU_DIR})")
    return (Path(fmu_dir_arg) if fmu_dir_arg is not None else None), None


def build_reported(out: Path, json_out: bool, **kw) -> int:
    """:func:`build` into ``out``; a failure is also one JSON error object for ``--json``
    callers (the compiler's message is on stderr)."""
    rc = build(str(out), **kw)
    if rc and json_out:
        from .errors import print_json_error

        what = "FMI 3.0 FMUs" if kw.get("fmi_version", 2) == 3 else "FMUs"
        what = "clocked " + what if kw.get("clocks") else what
        print_json_error("BuildError", f"building the project's {what} into {out} failed "
                         "(the compiler's message is on stderr)")
    return rc


def retry_after_build(call, json_out: bool, *, quiet: bool, prog: str, names=None,
                      may_build: bool = True):
    """``(call(), 0)``; when ``call`` fails because the project's FMUs are not built yet (a
    ScenarioError with :data:`~cosim.resolve.BUILD_HINT` about build/fmus: a fresh clone after
    `cosim run`, which builds only the default scenario's), build ``names`` (default: all) into
    build/fmus once, as `cosim run` does, and call again: ``(None, rc)`` if that build failed.
    Any other error, and a second failure, propagate to the caller, which reports them."""
    from .resolve import BUILD_HINT
    from .scenario import ScenarioError

    try:
        return call(), 0
    except ScenarioError as e:
        if not (may_build and e.hint == BUILD_HINT and "build/fmus" in e.message):
            raise
    rc = build_reported(PROJECT_FMU_DIR, json_out, quiet=quiet, names=names, prog=prog)
    return (None, rc) if rc else (call(), 0)


def project_fmus_needed(scenario, fmu_dir: str | None = None,
                        project_dir: Path = PROJECT_FMU_DIR) -> list[str]:
    """The project FMUs (``cosim build`` names) that ``scenario`` takes from ./build/fmus (or
    ``project_dir``), in its order: an FMU file given by another path, or not one of the
    project's, needs no build."""
    from fmu_catalog.build import FMU_NAMES

    base = Path(fmu_dir if fmu_dir is not None else scenario.fmu_dir)
    project = project_dir.resolve()
    out = []
    for spec in scenario.fmus.values():
        p = Path(spec.file) if Path(spec.file).is_absolute() else base / spec.file
        if p.suffix == ".fmu" and p.stem in FMU_NAMES and p.parent.resolve() == project:
            out.append(p.stem)
    return list(dict.fromkeys(out))


def run(args) -> int:
    """``cosim run``: check the scenario, build what is missing, run, write the results folder."""
    if args.no_plots:  # (report.html: its child is forked later, by cosim.results)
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
    from .errors import report
    from .results import CouplingRefused

    name = args.scenario or DEFAULT_SCENARIO
    quiet = args.quiet or args.json
    fmu_dir_arg = args.fmu_dir
    clocks = getattr(args, "clocks", False)
    if clocks and getattr(args, "fmi_version", None) != 3:
        report("cosim run", ValueError("--clocks runs the clocked FMI 3.0 builds: give --fmi 3 "
                                       "too"), args.json)
        return 2
    from_sweep, row = getattr(args, "from_sweep", None), getattr(args, "row", None)
    if (from_sweep is None) != (row is None) or (from_sweep and args.scenario):
        report("cosim run", ValueError("--from-sweep DIR and --row RUN_ID go together, without "
                                       "a SCENARIO"), args.json)
        return 2
    if from_sweep:  # one row of a sweep as a full run (issue 20)
        from .sweep.rerun import scenario_of_row

        try:
            name, sweep_fmu_dir = scenario_of_row(from_sweep, row)
        except (ScenarioError, OSError, ValueError) as e:
            report("cosim run", e, args.json)
            return 2
        fmu_dir_arg = fmu_dir_arg if fmu_dir_arg is not None else sweep_fmu_dir
    if getattr(args, "fmi_version", None) == 3:
        fmu3_dir = PROJECT_FMU3C_DIR if clocks else PROJECT_FMU3_DIR
        if fmu_dir_arg is not None and Path(fmu_dir_arg) != fmu3_dir:
            report("cosim run", ValueError(f"--fmi 3{' --clocks' * clocks} runs on {fmu3_dir}; it "
                                           f"cannot be combined with --fmu-dir {fmu_dir_arg}"),
                   args.json)
            return 2
        fmu_dir_arg = str(fmu3_dir)
    fmu_dir, rc = _prepare(name, fmu_dir_arg, quiet, "cosim run", args.json)
    if rc is not None:
        return rc
    try:
        result = run_scenario(name, out_dir=args.out, quiet=quiet, coupling=args.coupling,
                              fmu_dir=fmu_dir, plots=not args.no_plots, stop_time=args.stop_time,
                              fast=not args.python_loop, force=args.force,
                              jacobi_delay_ok=args.allow_jacobi_delay,
                              report=not getattr(args, "no_report", False))
    except (ScenarioError, CouplingRefused) as e:
        report("cosim run", e, args.json)
        return 2
    except FmuError as e:
        where = getattr(e, "out_dir", None)
        extra = f"partial results in {where} (marked INCOMPLETE)" if where else None
        if getattr(e, "diverged", None):  # which signal left its range first (issue 19.12)
            extra = f"the run diverged: {e.diverged}" + (f"; {extra}" if extra else "")
        report("cosim run", e, args.json, extra)
        return 1
    except OSError as e:  # --out exists, is locked by another run, or cannot be created
        report("cosim run", e, args.json)
        return 2
    if args.json:
        print(json.dumps(result.metrics, default=float))
    else:
        from .metrics import format_table

        print(format_table([result.metrics]))
        print(f"results: {result.out_dir}")
    return 0


def report_cmd(args) -> int:
    """``cosim report DIR [--out FILE] [--video OUT.mp4]``: the page of a results folder or a
    sweep folder (issue 20); bad input is one line and exit code 2."""
    from .errors import report as say
    from .report import ReportError, report_folder

    if args.video and (Path(args.video).suffix.lower() not in (".mp4", ".gif")
                       or args.fps < 1 or not args.speed > 0):  # before anything is written
        say("cosim report", ValueError(f"--video {args.video} --fps {args.fps} --speed "
                                       f"{args.speed}: expected an .mp4 or .gif file, fps >= 1 "
                                       "and speed > 0"), False)
        return 2
    try:
        page = report_folder(args.folder, args.out)
    except (ReportError, OSError) as e:
        say("cosim report", e, False)
        return 2
    if not args.quiet:
        print(f"wrote {page}")
    if args.video:
        from .report import write_video

        try:
            video = write_video(args.folder, args.video, fps=args.fps, speed=args.speed,
                                progress=not args.quiet)
        except (ReportError, OSError) as e:
            say("cosim report", e, False)
            return 2
        if not args.quiet:
            print(f"wrote {video}")
    return 0


def list_() -> int:
    from .api import DEFAULT_SCENARIO, list_scenarios

    for name, description in list_scenarios():
        mark = " (default)" if name == DEFAULT_SCENARIO else ""
        print(f"{name:<28} {description}{mark}")
    from .scenario import list_parameter_sets, list_systems  # docs/scenarios.md

    for title, items in (("systems (system = ...)", list_systems()),
                         ("parameter sets (parameter_sets = [...])", list_parameter_sets())):
        print(f"\n{title}:")
        for name, description in items:
            print(f"{name:<28} {description}")
    return 0


def compare(names: list[str], *, json_out: bool = False, fmu_dir: str | None = None,
            quiet: bool = False) -> int:
    """``cosim compare``: run (or read) each entry, one metrics table; builds like ``cosim run``.
    A results folder is read (an INCOMPLETE one is refused with its reason)."""
    import json

    from .api import FmuError, ScenarioError, compare as compare_table, compare_metrics
    from .errors import report
    from .results import IncompleteResultsError, read_results_metrics

    to_run = []
    for n in names:
        if Path(n).is_dir():  # a results folder: nothing to run, but say now if it is unusable
            try:
                read_results_metrics(n)
            except (IncompleteResultsError, OSError, ValueError) as e:
                report("cosim compare", e, json_out)
                return 2
            continue
        if len(Path(n).parts) > 1 and Path(n).suffix != ".toml" and not Path(n).exists():
            # a path that is neither a folder nor a scenario file: say both were looked for
            report("cosim compare", ScenarioError(
                n, "(file)", "no such results folder or scenario file",
                "a results folder of cosim run, a scenario TOML file or the name of a shipped "
                "scenario (cosim list)"), json_out)
            return 2
        to_run.append(n)
    if to_run:  # the project's FMUs are checked once, in one report, for every scenario
        _, rc = _prepare(to_run, fmu_dir, quiet or json_out, "cosim compare", json_out)
        if rc is not None:
            return rc
    try:
        if json_out:
            print(json.dumps(compare_metrics(names, fmu_dir=fmu_dir, quiet=True), default=float))
        else:
            print(compare_table(names, fmu_dir=fmu_dir, quiet=quiet))
    except (ScenarioError, FmuError, IncompleteResultsError, OSError) as e:
        report("cosim compare", e, json_out)
        return 1
    return 0


def _comment_above(lines: list[str], i: int) -> str:
    """The comment block that documents the entry on line ``i`` of a TOML file: the ``#`` lines
    above it, looking past sibling entries (``B`` shares ``K``'s comment) and a table header,
    up to a blank line."""
    found: list[str] = []
    j = i - 1
    while j >= 0 and lines[j].strip():
        t = lines[j].strip()
        if t.startswith("#"):
            found.append(t.lstrip("#").strip())
        elif found and not t.startswith("["):  # an earlier entry above this comment block
            break
        j -= 1
    return " ".join(reversed(found)).strip()


def _fmt_value(v) -> str:
    import numpy as np

    a = np.asarray(v, dtype=float)
    if a.ndim == 0:
        return f"{float(a):.6g}"
    return "[" + ", ".join(f"{x:.6g}" for x in a.ravel()) + "]"


def print_params(path: str | None = None) -> int:
    """``cosim params``: every value of the parameter set with its unit, its source and the
    comment of the parameter file that explains it (an "assumed" value's reasoning)."""
    import re
    import tomllib

    from sip_physics.parameters import DATA_DIR, load_parameter_set

    file = Path(path) if path else DATA_DIR / "default.toml"
    ps = load_parameter_set(file)
    text = file.read_text()
    lines = text.splitlines()
    doc = tomllib.loads(text)
    table = ""
    where: dict[str, int] = {}
    for i, ln in enumerate(lines):  # line of every entry, as "table.key"
        h = re.match(r"\s*\[([^\]]+)\]", ln)
        if h:
            table = h[1].strip()
            where.setdefault(table, i)
            continue
        k = re.match(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*=", ln)
        if k:
            where.setdefault(f"{table}.{k[1]}" if table else k[1], i)
    P = ps.params
    print(f"parameter set '{ps.name}' ({file}, hash {ps.hash()[:16]}); SI units; in a "
          "scenario: [fmus.plant.parameters] \"m[9]\" = ... (the same names on the "
          "model-based controllers)")
    for key, source in ps.sources.items():
        if key.startswith("body."):
            k = int(key.split(".")[1])
            # the names a scenario sets ([fmus.plant.parameters] "m[9]" = ...), issue 19.16
            values = [(f"m[{k}]", P.m[k - 1], "kg", "mass"),
                      (f"com[{k},1..3]", P.com[k - 1], "m", "centre of mass x y z"),
                      (f"I[{k},1..6]", P.inertia[k - 1], "kg.m2", "inertia xx yy zz xy xz yz")]
            print(f"{key}")
            for name, v, unit, what in values:
                print(f"    {name} = {_fmt_value(v)} {unit} ({what})")
        else:
            entry = doc
            for part in key.split("."):
                entry = entry.get(part, {}) if isinstance(entry, dict) else {}
            value = entry.get("value") if isinstance(entry, dict) else None
            unit = entry.get("unit", "") if isinstance(entry, dict) else ""
            print(f"{key} = {_fmt_value(value) if value is not None else '?'} {unit}".rstrip())
        print(f"    source: {source}")
        line = where.get(key, where.get(key.rsplit(".", 1)[0] if "." in key else key))
        note = _comment_above(lines, line) if line is not None else ""
        if key.startswith("body.") and int(key.split(".")[1]) <= 6:
            note = doc.get("robot_links", {}).get("source", "")
        if note:
            print(f"    comment: {note}")
    return 0


def docs(fmu_dir: str, out: str, *, check: bool = False) -> int:
    """``cosim docs``: the FMU variable reference from the FMUs' modelDescription.xml."""
    from .fmu_docs import write

    if Path(fmu_dir) == Path("build/fmus"):
        rc = build(fmu_dir, quiet=True)
        if rc:
            return rc
    try:
        same, _ = write(fmu_dir, out, check=check, shown_dir=str(fmu_dir))
    except (OSError, ValueError) as e:
        print(f"cosim docs: {e}", file=sys.stderr)
        return 2
    if check and not Path(out).is_file():  # not stale: absent (issue 19 item 16)
        print(f"{out}: missing: run `cosim docs` to write it" if Path(out) == Path(
            "docs/fmu-variables.md") else f"{out}: missing: run `cosim docs --out {out}` to write it")
        return 1
    if check:  # the advice repeats the non-default folders, so following it makes --check pass
        again = " ".join(["cosim docs"] + ([f"--fmu-dir {fmu_dir}"] if Path(fmu_dir) != Path(
            "build/fmus") else []) + ([f"--out {out}"] if Path(out) != Path(
            "docs/fmu-variables.md") else []))
        print(f"{out}: {'up to date' if same else f'STALE: run `{again}` and commit it'}")
        return 0 if same else 1
    print(f"{out}: {'unchanged' if same else 'written'} (from {fmu_dir})")
    return 0


def build(out: str | None, *, force: bool = False, quiet: bool = False,
          names: list[str] | None = None, prog: str = "cosim build", source: str = "python",
          fmi_version: int = 2, clocks: bool = False) -> int:
    """Build the project's FMUs ``names`` (default: all) into ``out``: one line per FMU, "up to
    date" or "rebuilt (reason)", and which swing-up trajectory was used. ``source="modelica"``:
    the plants that have a Modelica build route, from modelica/SIPCosim (issue 13).
    ``fmi_version=3``: every FMU as FMI 3.0, by default into build/fmus3."""
    if source == "modelica" and fmi_version != 2:
        print(f"{prog}: --from modelica builds FMI 2.0 FMUs only; drop --fmi 3", file=sys.stderr)
        return 2
    if clocks and (fmi_version != 3 or source != "python"):
        print(f"{prog}: --clocks builds the clocked FMI 3.0 controllers; give --fmi 3 (and no "
              "--from modelica)", file=sys.stderr)
        return 2
    if names:  # a mistyped name is a usage error, with the names of the route and a suggestion
        rc = _check_fmu_names(names, source, prog)
        if rc:
            return rc
    if source == "modelica":
        from sip_plants.from_modelica import build_from_modelica

        out = out or "build/fmus-modelica"
        try:
            paths = build_from_modelica(Path(out), force=force, progress=None if quiet else print,
                                        names=names)
        except Exception as e:  # pymoca's or the compiler's message, naming the model
            if _caused_by_interrupt(e):
                raise KeyboardInterrupt from e
            print(f"{prog}: {e}", file=sys.stderr)
            return 1
        if not quiet:
            for p in paths:
                print(p)
        return 0
    from fmu_catalog.build import build_report

    out = out or ("build/fmus" if fmi_version == 2 else
                  str(PROJECT_FMU3C_DIR) if clocks else f"build/fmus{fmi_version}")
    try:
        build_report(Path(out), force=force, progress=None if quiet else print, names=names,
                     fmi_version=fmi_version, clocks=clocks)
    except Exception as e:  # a failed build names the FMU and the compiler error
        if _caused_by_interrupt(e):
            raise KeyboardInterrupt from e
        print(f"{prog}: {e}", file=sys.stderr)
        return 1
    return 0


def _check_fmu_names(names: list[str], source: str, prog: str) -> int:
    from fmu_catalog.build import FMU_NAMES

    from .scenario_schema import suggest

    if source == "modelica":
        from sip_plants.from_modelica import FACTORIES as known
    else:
        known = FMU_NAMES
    for n in names:
        if n not in known:
            what = "has no Modelica build route" if n in FMU_NAMES else "is not an FMU of the project"
            hint = suggest(n, known)
            who = "--from modelica builds" if source == "modelica" else "the project builds"
            print(f"{prog}: {n!r} {what}{'; ' + hint if hint else ''}; {who} "
                  f"{', '.join(known)}", file=sys.stderr)
            return 2
    return 0


def _caused_by_interrupt(e: BaseException) -> bool:
    """Ctrl-C that reached Python inside a C extension comes back as another exception (CasADi:
    "SystemError: ... returned a result with an exception set"), with the KeyboardInterrupt in
    its chain: it is an interruption, not a failed build."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def validate(fmus: list[str]) -> int:
    """One line per problem of each FMU (or "ok"); an unreadable, damaged or crashing FMU is
    reported and the next one is still checked."""
    from fmu_build.files import FmuArchiveError, check_fmu_archive
    from fmu_build.validate import validate_fmu

    bad = 0
    for f in fmus:
        if not Path(f).is_file():
            from fmu_catalog import FMU_NAMES

            from .resolve import missing_fmu_hint

            hint = missing_fmu_hint(f, project_names=FMU_NAMES)
            print(f"{f}: no such file" + (f" ({hint})" if hint else ""))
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


def bench(names: list[str], *, json_only: bool = False, folder: Path | None = None) -> int:
    """Run benchmarks/bench_<name>.py scripts (each prints one JSON object) and merge them;
    exit 1 when one fails, with its first error line."""
    import json
    import subprocess

    here = Path(__file__).resolve().parent.parent / "benchmarks"
    if folder is None:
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
    merged, failures = {}, []
    if not json_only and len(scripts) > 1:
        print(f"cosim bench: {len(scripts)} benchmarks, about 10 min on 2 idle cores "
              "(name some to run fewer: cosim bench --help)", file=sys.stderr)
    for script in scripts:
        if not json_only:
            print(f"running {script.name} ...", file=sys.stderr)
        proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True)
        try:
            result = json.loads(proc.stdout) if proc.returncode == 0 else None
        except json.JSONDecodeError:
            result = None
        if result is None:  # a failed benchmark: its first error line, and a non-zero exit
            line = first_error_line(proc.stderr) or f"exit {proc.returncode}, no message"
            failures.append(f"{script.stem[6:]}: {line}")
            result = {"error": line, "exit_code": proc.returncode, "stderr": proc.stderr[-2000:]}
        merged[script.stem[6:]] = result
    print(json.dumps(merged, indent=2))
    for f in failures:
        print(f"cosim bench: {f}", file=sys.stderr)
    return 1 if failures else 0


def first_error_line(stderr: str) -> str:
    """The line of a failed benchmark's stderr that says what went wrong: a traceback's
    exception line, else the first line naming an error, else the last line."""
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    if not lines:
        return ""
    if any(ln.startswith("Traceback (most recent call last)") for ln in lines):
        for ln in reversed(lines):  # the exception: "Type: message" after the frames
            if not ln.startswith(("File ", "^", "~")) and not ln.startswith("Traceback"):
                return ln
    import re

    for ln in lines:
        if re.search(r"\b(error|failed|fatal)\b", ln, re.IGNORECASE):
            return ln
    return lines[-1]


def export(args) -> int:
    """``cosim export``: a fused FMU (``--fmu``) or an SSP package (``--ssp``) of a scenario."""
    from .api import ScenarioError, load_scenario, resolve
    from .export import ExportError
    from .export.fused import build_fused
    from .export.ssp import build_ssp
    from fmu_build.errors import BuildError

    def names(v):
        return [n.strip() for n in v.split(",") if n.strip()] if v else None

    if args.cross_check:
        return _export_cross_check(args)
    if args.scenario is None:
        print("cosim export: a scenario is required with --fmu and --ssp (see `cosim list`)",
              file=sys.stderr)
        return 2

    if args.fmu and args.fuse:
        print("cosim export: --fuse goes with --ssp; with --fmu use --only", file=sys.stderr)
        return 2
    if args.ssp and args.only:
        print("cosim export: --only goes with --fmu; with --ssp use --fuse", file=sys.stderr)
        return 2
    if args.ssp and args.fmi_version != 2:
        print("cosim export: --ssp writes SSP 1.0, whose packages reference FMI 2.0 FMUs "
              "(no importer here runs SSP with FMI 3.0; libcosim has no FMI 3 support); "
              "drop --fmi 3, or export a fused FMI 3.0 FMU with --fmu OUT.fmu --fmi 3",
              file=sys.stderr)
        return 2
    fmu_dir, rc = _prepare(args.scenario, args.fmu_dir, args.quiet, "cosim export")
    if rc is not None:
        return rc
    try:
        resolved = resolve(load_scenario(args.scenario), fmu_dir=fmu_dir)
        fmi3 = [f"{n} ({resolved.fmu_paths[n]})" for n, m in resolved.models.items()
                if m.md.fmiVersion != "2.0"]
        if fmi3:  # the fused FMU (either version) and the SSP are built from FMI 2.0 FMUs
            raise ExportError("the export is built from FMI 2.0 FMUs; FMI 3.0: "
                              f"{', '.join(fmi3)} (export from the FMI 2.0 builds, build/fmus; "
                              "--fmi 3 makes the fused FMU FMI 3.0)")
        if args.fmu:
            if not args.quiet:  # 13-22 s of code generation and compiling (issue 19 item 15)
                print(f"cosim export: fusing {', '.join(names(args.only) or resolved.models)} "
                      f"into {args.fmu}: generating and compiling C (about 15-25 s) ...",
                      file=sys.stderr, flush=True)
            out = build_fused(resolved, Path(args.fmu), only=names(args.only),
                              fmi_version=args.fmi_version)
        else:
            out = build_ssp(resolved, Path(args.ssp), fuse=names(args.fuse), fused_name=args.name)
    except (ScenarioError, ExportError) as e:
        print(f"cosim export: {e}", file=sys.stderr)
        return 2
    except BuildError as e:
        print(f"cosim export: compiling the fused FMU failed: {e}", file=sys.stderr)
        return 1
    except OSError as e:  # a read-only folder, a full disk: one line (issue 19 item 4)
        return _write_failed("cosim export", args.fmu or args.ssp, e)
    if not args.quiet:
        print(f"wrote {out}")
        if args.ssp and not args.fuse:
            print("note: engines that step Jacobi-style (OSP libcosim, fmpy.ssp) delay every "
                  "feedthrough hop by one step; fuse the controllers (e.g. --fuse "
                  "sensors,swingup,cascade,supervisor) so that the loop has one hop")
    return 0


def _export_cross_check(args) -> int:
    """``cosim export --cross-check DIR``: the FMI Cross-Check vendor layout, references inside
    the FMUs (cosim.export.crosscheck)."""
    from .api import DEFAULT_SCENARIO, ScenarioError
    from .export import ExportError
    from .export.crosscheck import export_cross_check
    from fmu_build.errors import BuildError

    if args.only or args.fuse:
        print("cosim export: --cross-check writes every project FMU; drop --only and --fuse",
              file=sys.stderr)
        return 2
    scenario = args.scenario or DEFAULT_SCENARIO
    fmu_dir, rc = _prepare(scenario, args.fmu_dir, True, "cosim export")  # checks the scenario
    if rc is not None:
        return rc
    fmu_dir = fmu_dir or PROJECT_FMU_DIR  # every project FMU, not only the scenario's:
    rc = build_reported(fmu_dir, False, quiet=args.quiet, prog="cosim export") \
        if fmu_dir == PROJECT_FMU_DIR else 0
    fmu_dir3 = None
    if not rc and args.fmi_version == 3:  # --fmi 3: the FMI 3.0 builds too, same references
        fmu_dir3 = PROJECT_FMU3_DIR
        rc = build_reported(fmu_dir3, False, quiet=args.quiet, prog="cosim export",
                            fmi_version=3)
    if rc:
        return rc
    try:
        dirs = export_cross_check(Path(args.cross_check), fmu_dir, scenario=scenario,
                                  fmu_dir3=fmu_dir3)
    except (ScenarioError, ExportError) as e:
        print(f"cosim export: {e}", file=sys.stderr)
        return 2
    except BuildError as e:
        print(f"cosim export: compiling the fused FMU failed: {e}", file=sys.stderr)
        return 1
    if not args.quiet:
        print(f"wrote {len(dirs)} model folders under {Path(args.cross_check) / 'fmus'} "
              f"(check: python -m fmpy.cross_check.validate_vendor_repo {args.cross_check})")
    return 0


def _write_failed(prog: str, target: str, e: OSError) -> int:
    """One line for a file that could not be written: exit 2 when the path is unusable (a
    read-only or missing folder), 1 when the write itself failed (a full disk, an I/O error)."""
    import errno

    why = e.strerror or str(e)
    where = e.filename or target
    print(f"{prog}: cannot write {where}: {why}", file=sys.stderr)
    return 2 if e.errno in (errno.EACCES, errno.EROFS, errno.ENOENT, errno.ENOTDIR,
                            errno.EISDIR, errno.EPERM) else 1
