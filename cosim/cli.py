"""The ``cosim`` command line: build and validate FMUs, compute trajectories, run scenarios."""

from __future__ import annotations

import argparse
import sys

from . import __version__


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="cosim",
        description="Spherical inverted pendulum on a KUKA LWR IV+: build the plant and controller "
        "FMUs, compute the swing-up trajectory and co-simulate the thesis scenarios.",
    )
    p.add_argument("--version", action="version", version=f"cosim {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    r = sub.add_parser("run", help="run a scenario (default: thesis-stabilization), building missing or changed FMUs")
    r.add_argument("scenario", nargs="?", default=None, help="scenario name (see `cosim list`) or TOML file")
    r.add_argument("--out", default=None,
                   help="results folder (default: results/<name>-<time>); must not exist or be empty")
    r.add_argument("--force", action="store_true",
                   help="replace the results of an earlier run in --out (never a foreign folder)")
    r.add_argument("--json", action="store_true",
                   help="print the metrics as one JSON object, nothing else (on failure: {\"error\": ...})")
    r.add_argument("--coupling", choices=["gauss-seidel", "jacobi"], default=None,
                   help="override the scenario's coupling (jacobi is refused where it delays a "
                   "feedback loop, see --allow-jacobi-delay)")
    r.add_argument("--allow-jacobi-delay", action="store_true",
                   help="run jacobi coupling even though it delays a feedback loop by one step "
                   "per direct-feedthrough FMU")
    r.add_argument("--fmu-dir", default=None,
                   help="FMU folder (default: the scenario's fmu_dir; build/fmus is built if missing)")
    r.add_argument("--fmi", dest="fmi_version", type=int, choices=[2, 3], default=None,
                   help="3: run on the FMI 3.0 builds of the project's FMUs (build/fmus3, built "
                   "if missing; same as --fmu-dir build/fmus3)")
    r.add_argument("--clocks", action="store_true",
                   help="with --fmi 3: the clocked controllers (build/fmus3-clocked, built if "
                   "missing), scheduled by their clock ticks in Event Mode (docs/fmi3.md)")
    r.add_argument("--stop-time", type=float, default=None, help="override the scenario's stop time (s)")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument("--no-report", action="store_true", help="skip report.html (cosim report)")
    r.add_argument("--from-sweep", metavar="DIR", default=None,
                   help="re-run one row of the sweep in DIR as a full run (with --row)")
    r.add_argument("--row", metavar="RUN_ID", default=None,
                   help="the run_id of the row to re-run (with --from-sweep), e.g. 0:3")
    r.add_argument("--python-loop", action="store_true",
                   help="step with the Python reference loop instead of the C kernel (same results)")
    r.add_argument("--quiet", action="store_true", help="no progress output")

    sub.add_parser("list", help="list the shipped scenarios")

    # --- cosim report (issue 20): the self-contained report page of a results or sweep folder
    rp = sub.add_parser("report", help="write report.html of a results folder or a sweep folder")
    rp.add_argument("folder", metavar="RESULTS_DIR", help="a results folder of cosim run, or a sweep folder")
    rp.add_argument("--out", default=None, help="the page to write (default: RESULTS_DIR/report.html)")
    rp.add_argument("--video", metavar="OUT.mp4", default=None,
                    help="also render the 3D replay to a video (.mp4, or .gif)")
    rp.add_argument("--fps", type=int, default=25, help="--video: frames per second (default 25)")
    rp.add_argument("--speed", type=float, default=1.0,
                    help="--video: simulated seconds per second of video (default 1)")
    rp.add_argument("--quiet", action="store_true", help="print nothing but errors")

    c = sub.add_parser("compare", help="run scenarios (or read results folders) and print one metrics table")
    c.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                   help="scenario name (see `cosim list`), TOML file or results folder (read, not re-run)")
    c.add_argument("--json", action="store_true",
                   help="print the metrics of every run as JSON (on failure: {\"error\": ...})")
    c.add_argument("--fmu-dir", default=None, help="FMU folder (default: each scenario's, built if it is build/fmus)")
    c.add_argument("--quiet", action="store_true", help="no progress output")

    b = sub.add_parser("build", help="build every FMU (only what changed)")
    b.add_argument("--out", default=None,
                   help="output folder (default: build/fmus; with --from modelica: build/fmus-modelica)")
    b.add_argument("--force", action="store_true", help="rebuild even if nothing changed")
    b.add_argument("--quiet", action="store_true", help="no progress output")
    b.add_argument("--from", dest="source", choices=["python", "modelica"], default="python",
                   help="python: every FMU of fmu_catalog (sip_plants, pyfmu_controllers; default); "
                   "modelica: the plants SphericalPendulumCartesian, SphericalPendulumRobot and "
                   "SphericalPendulumRobotElastic from modelica/SIPCosim through pymoca (BLT sorting)")
    b.add_argument("names", nargs="*", metavar="FMU", help="FMUs to build (default: all of the route)")
    b.add_argument("--fmi", dest="fmi_version", type=int, choices=[2, 3], default=2,
                   help="FMI version of the FMUs: 2 (default, into build/fmus) or 3 (FMI 3.0, "
                   "same runtime core, into build/fmus3)")
    b.add_argument("--clocks", action="store_true",
                   help="with --fmi 3: every sampled controller with a periodic input clock of "
                   "interval Ts, Co-Simulation with Event Mode, into build/fmus3-clocked "
                   "(docs/fmi3.md)")

    v = sub.add_parser("validate", help="run the project's compliance checks on FMUs",
                       description="Check FMI 2.0 and 3.0 FMUs: the archive, the model "
                       "description, the project's compliance checks and fmpy's; one line per "
                       "problem, or 'ok'. Exit 1 when any FMU has a problem.")
    v.add_argument("fmus", nargs="+", metavar="FMU",
                   help="FMU files to check, e.g. build/fmus/*.fmu")

    t = sub.add_parser("trajectory", help="solve the swing-up optimal control problem (chapter 3)")
    t.add_argument("--stage", choices=["cartesian", "full"], default="full",
                   help="cartesian: step 1 (3.1); full: steps 1-3 up to --nodes (default)")
    t.add_argument("--nodes", type=int, default=None, help="collocation points N (default 80 / 2001)")
    t.add_argument("--json", action="store_true", help="print one JSON object, nothing else")
    t.add_argument("--out", default=None, help="write the trajectory artifact to this file")
    t.add_argument("--quiet", action="store_true", help="no progress output")
    t.add_argument("--ipopt-log", action="store_true",
                   help="also print IPOPT's iteration log (about 160 lines)")

    lm = sub.add_parser("limit", help="the physical limit: largest recoverable push, shortest swing-up "
                        "(OCPs within Table A.1; writes cosim/score/physical_limit.json)")
    lm.add_argument("--out", default=None, help="the JSON file (default: cosim/score/physical_limit.json; "
                    "with --fast-trajectory: pyfmu_controllers/data/swingup_fast_trajectory.npz)")
    lm.add_argument("--horizon", type=float, default=1.0, help="recovery horizon after the pulse (s, default 1.0)")
    lm.add_argument("--nodes", type=int, default=30, help="collocation intervals of the recovery (default 30)")
    lm.add_argument("--workers", type=int, default=1, help="processes for the four push directions (default 1)")
    lm.add_argument("--fast-trajectory", action="store_true",
                    help="compute the fast swing-up trajectory artifact instead (SwingUpLQRFast)")
    lm.add_argument("--smooth", action="store_true",
                    help="with --fast-trajectory: the smooth variant with joint acceleration bounds "
                    "(SwingUpLQRSmooth, pyfmu_controllers/data/swingup_smooth_trajectory.npz)")
    lm.add_argument("--lag-fraction", type=float, default=None,
                    help="with --smooth: |qdd_i| <= FRACTION qd_max_i / T1 on joints 1-7 (Table A.1, T1 = 15 ms of "
                    "the D-T1 filter, 5.2; default 0.2; docs/physical-limit.md, \"The smooth fast swing-up\")")
    lm.add_argument("--pendulum-accel", type=float, default=None,
                    help="with --smooth: |qdd_8|, |qdd_9| <= this (rad/s^2; default 77, the thesis "
                    "trajectory's peak; 0: unbounded)")
    lm.add_argument("--json", action="store_true", help="also print the result as one JSON object")
    lm.add_argument("--quiet", action="store_true", help="no progress output")

    bn = sub.add_parser("bench", help="run benchmarks (from a source checkout) and print JSON",
                        description="Run benchmarks/bench_NAME.py (each prints one JSON object) and "
                        "print them merged; a failing benchmark makes the exit code 1, with its "
                        "first error line. All of them take about 10 min on 2 idle cores.")
    bn.add_argument("names", nargs="*", metavar="NAME",
                    help="benchmarks to run (default: all): " + ", ".join(_bench_names()))
    bn.add_argument("--json", action="store_true", help="print only the JSON object")

    sub.add_parser("params", help="print the default parameter set: values, units, sources, comments")

    dc = sub.add_parser("docs", help="regenerate docs/fmu-variables.md from the built FMUs")
    dc.add_argument("--fmu-dir", default="build/fmus",
                    help="FMU folder (default: build/fmus, built first if anything changed)")
    dc.add_argument("--out", default="docs/fmu-variables.md",
                    help="the file to write (default: docs/fmu-variables.md)")
    dc.add_argument("--check", action="store_true",
                    help="write nothing; exit 1 if the file differs from what the FMUs say")

    # -- cosim export (issue 11): the system for other tools
    e = sub.add_parser("export", help="write a scenario as one fused FMU or as an SSP 1.0 package")
    e.add_argument("scenario", nargs="?", default=None,
                   help="scenario name (see `cosim list`) or TOML file (--cross-check: the "
                   "scenario the references are recorded in, default thesis-stabilization)")
    eo = e.add_mutually_exclusive_group(required=True)
    eo.add_argument("--fmu", metavar="OUT.fmu", help="fuse the components into one Co-Simulation "
                    "FMU (FMI 2.0, or 3.0 with --fmi 3)")
    eo.add_argument("--ssp", metavar="OUT.ssp", help="write an SSP 1.0 package (FMUs, .ssd, .ssv)")
    eo.add_argument("--cross-check", metavar="DIR", dest="cross_check", default=None,
                    help="write the project's FMI 2.0 FMUs, each with its reference result "
                    "(FMI-LS-REF), in the FMI Cross-Check vendor layout (docs/cross-check.md); "
                    "with --fmi 3 also the FMI 3.0 builds under fmus/3.0/")
    e.add_argument("--only", metavar="A,B,...", default=None,
                   help="--fmu: the components to fuse (default: all)")
    e.add_argument("--fuse", metavar="A,B,...", default=None,
                   help="--ssp: fuse these components into one FMU inside the package")
    e.add_argument("--name", default="controller",
                   help="--ssp --fuse: instance name of the fused component (default: controller)")
    e.add_argument("--fmu-dir", default=None, help="FMU folder (default: the scenario's "
                   "fmu_dir; build/fmus is built if missing)")
    e.add_argument("--fmi", dest="fmi_version", type=int, choices=[2, 3], default=2,
                   help="--fmu: FMI version of the fused FMU, 2 (default) or 3 (FMI 3.0 "
                   "Co-Simulation; built from the same FMI 2.0 components)")
    e.add_argument("--quiet", action="store_true", help="no progress output")

    # --- cosim sweep (issue 9): parameter sweeps and variant comparisons on Dask
    sw = sub.add_parser("sweep", help="run a parameter sweep (grid or Monte-Carlo) x variants on Dask")
    from .sweep.command import add_arguments as _sweep_arguments
    _sweep_arguments(sw)

    # --- cosim score (issue 18): the robustness protocol, a leaderboard of variants
    sc = sub.add_parser("score", help="score controller variants on the robustness protocol "
                        "(a sweep on Dask; docs/score.md)")
    from .score.command import add_arguments as _score_arguments
    _score_arguments(sc)
    return p


def _bench_names() -> list[str]:
    """The benchmarks of the source checkout (benchmarks/bench_NAME.py), for --help."""
    from pathlib import Path

    folder = Path(__file__).resolve().parent.parent / "benchmarks"
    return sorted(p.stem[6:] for p in folder.glob("bench_*.py")) or ["(none: not a source checkout)"]


class _Parser(argparse.ArgumentParser):
    """Usage errors as a JSON error object too when ``--json`` was asked for."""

    json_wanted = False

    def error(self, message):
        if _Parser.json_wanted:
            from .errors import print_json_error

            print_json_error("UsageError", f"{self.prog}: {message}")
            self.exit(2)
        super().error(message)


class _CtrlC:
    """Python's Ctrl-C handler that also remembers the Ctrl-C: a C extension (CasADi) that
    checks for signals may take the KeyboardInterrupt and carry on, and the command then ends
    normally; it must still report the interruption."""

    seen = False

    @classmethod
    def install(cls):
        """Installs the handler (not over an ignored SIGINT, nor outside the main thread);
        returns what to restore, or None."""
        import signal
        import threading

        cls.seen = False
        if threading.current_thread() is not threading.main_thread():
            return None
        if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
            return None
        signal.signal(signal.SIGINT, cls._handler)
        return signal.default_int_handler

    @staticmethod
    def restore(previous) -> None:
        import signal

        if previous is not None:
            signal.signal(signal.SIGINT, previous)

    @classmethod
    def _handler(cls, signum, frame):
        cls.seen = True
        raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    _Parser.json_wanted = "--json" in argv
    previous = _CtrlC.install()
    try:
        code = _dispatch(argv)
        if _CtrlC.seen and code != 130:  # taken by a C extension on the way: still an
            raise KeyboardInterrupt           # interruption (130: the command reported it)
        return code
    except KeyboardInterrupt as e:  # Ctrl-C: one line, the conventional exit code 128 + SIGINT
        where = getattr(e, "out_dir", None)
        if getattr(e, "plots_skipped", False):  # Ctrl-C while plotting: the run itself finished
            print(f"cosim: interrupted while drawing the plots; the run finished: results in "
                  f"{where} (complete, without plots)", file=sys.stderr)
        else:
            print("cosim: interrupted" + (f"; partial results in {where} (marked INCOMPLETE)"
                                          if where else ""), file=sys.stderr)
        if _Parser.json_wanted:
            from .errors import print_json_error

            print_json_error("KeyboardInterrupt", "interrupted",
                             out_dir=str(where) if where else None)
        return 130
    except BrokenPipeError:  # e.g. `cosim trajectory | head`: the reader left, stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except Exception as e:  # a bug: under --json still one JSON object, then the traceback
        if _Parser.json_wanted:
            from .errors import print_json_error

            print_json_error(type(e).__name__, str(e), internal=True)
        raise
    finally:
        _CtrlC.restore(previous)


def _dispatch(argv: list[str] | None) -> int:
    args = _parser().parse_args(argv)
    if args.command is None:
        _parser().print_help()
        return 0
    if args.command == "run":
        from .commands import run
        return run(args)
    if args.command == "list":
        from .commands import list_
        return list_()
    if args.command == "report":
        from .commands import report_cmd
        return report_cmd(args)
    if args.command == "compare":
        from .commands import compare
        return compare(args.scenarios, json_out=args.json, fmu_dir=args.fmu_dir, quiet=args.quiet)
    if args.command == "params":
        from .commands import print_params
        return print_params()
    if args.command == "docs":
        from .commands import docs
        return docs(args.fmu_dir, args.out, check=args.check)
    if args.command == "build":
        from .commands import build
        return build(args.out, force=args.force, quiet=args.quiet, source=args.source,
                     fmi_version=args.fmi_version, names=args.names or None,
                     clocks=args.clocks)
    if args.command == "trajectory":
        from pyfmu_controllers.trajectory_cli import run_trajectory
        return run_trajectory(args)
    if args.command == "limit":
        from pyfmu_controllers.limit_cli import run_limit
        return run_limit(args)
    if args.command == "bench":
        from .commands import bench
        return bench(args.names, json_only=args.json)
    if args.command == "export":
        from .commands import export
        return export(args)
    if args.command == "sweep":
        from .sweep.command import main as sweep_main
        return sweep_main(args)
    if args.command == "score":
        from .score.command import main as score_main
        return score_main(args)
    if args.command == "validate":
        from .commands import validate
        return validate(args.fmus)
    return 2


if __name__ == "__main__":
    sys.exit(main())
