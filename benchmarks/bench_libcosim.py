"""Microseconds per communication step: OSP libcosim (libcosimpy) vs our master, same run.

Prints one JSON object. Both engines run the same FMUs, parameters, connections, recorded
variables and 1 ms grid, and the recordings are compared (``max_abs_diff``):

- ``tvlqr_loop``: the real FMUs of :func:`cosim.interop.tvlqr_loop_scenario` (rigid 9-DOF
  plant + swing-up TVLQR + disturbance, 2 s = 2000 steps, 55 recorded variables);
- ``trivial_chain``: N trivial FMUs (an integrator and N-1 gains in a feedthrough chain closing
  the loop, as in ``bench_master.py`` and DESIGN.md section 8; one recorded variable).

Per system: ``ours_jacobi_us_per_step`` (``cosim.master``, ``coupling = "jacobi"``, the
scheme libcosim implements), ``ours_gauss_seidel_us_per_step`` (our default, for reference),
``libcosim_us_per_step`` (``cosim_execution_step`` over steps 2..n; step 1 also initializes
and is left out, as our loop time leaves out initialization) and
``libcosim_over_ours_jacobi``. Best of ``--repeat`` runs. libcosim steps the FMUs of one
step in parallel on its worker threads (``cpu_count`` says how many cores there are).

The real FMUs come from ``fmu_catalog.build.build_all`` into ``--fmu-dir`` (default
build/fmus; a no-op when they are current). libcosim's console log goes to stderr.

Usage: ``python benchmarks/bench_libcosim.py [--repeat 3] [--fmus 6] [--chain-steps 20000]
[--fmu-dir build/fmus] [--skip-chain]``
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import shutil
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

from bench_master import scenario_text  # the same chain the master benchmark times

ROOT = Path(__file__).resolve().parents[1]


@contextmanager
def c_stdout_to_stderr():
    """libcosim logs to the C stdout; keep stdout for the JSON object."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def measure(resolved, repeat: int) -> dict:
    from cosim.interop import compare_results, run_libcosim
    from cosim.master import simulate

    jac, gs, lc = [], [], []
    diff = 0.0
    for _ in range(repeat):
        a = simulate(resolved, coupling="jacobi")
        jac.append(a.loop_seconds / a.steps)
        g = simulate(resolved, coupling="gauss-seidel")
        gs.append(g.loop_seconds / g.steps)
        b = run_libcosim(resolved, log_level="ERROR")
        lc.append(b.loop_seconds / b.loop_steps)
        diff = max(diff, compare_results(a, b)["max_abs_diff"])
        del b
        gc.collect()  # free the libcosim execution (and its FMU copies) now
    us = lambda v: round(min(v) * 1e6, 2)  # noqa: E731
    out = {"fmus": len(resolved.models), "steps": resolved.scenario.n_steps,
           "recorded_variables": len(a.names),
           "ours_jacobi_us_per_step": us(jac), "ours_gauss_seidel_us_per_step": us(gs),
           "libcosim_us_per_step": us(lc)}
    out["libcosim_over_ours_jacobi"] = round(out["libcosim_us_per_step"]
                                             / out["ours_jacobi_us_per_step"], 2)
    out["max_abs_diff"] = diff
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    ap.add_argument("--fmus", type=int, default=6, help="trivial chain: number of FMUs (>= 2)")
    ap.add_argument("--chain-steps", type=int, default=20000)
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmus"))
    ap.add_argument("--skip-chain", action="store_true", help="only the real-FMU system")
    args = ap.parse_args(argv)

    from cosim.interop import TVLQR_LOOP_FMUS, libcosim_version, tvlqr_loop_scenario
    from cosim.scenario import parse_scenario, resolve
    from fmu_catalog.build import build_all

    out: dict = {"benchmark": "libcosim_vs_master", "step_size_s": 1e-3}
    with c_stdout_to_stderr():
        fmu_dir = Path(args.fmu_dir)
        build_all(fmu_dir, names=TVLQR_LOOP_FMUS)
        out["tvlqr_loop"] = measure(resolve(tvlqr_loop_scenario(fmu_dir, 2.0)), args.repeat)
        if not args.skip_chain:
            sys.path.insert(0, str(ROOT / "tests" / "cosim"))
            from cosim_test_models import gain, integrator  # tests/cosim/cosim_test_models.py

            from fmu_build.fmu import build_fmu

            tmp = Path(tempfile.mkdtemp(prefix="bench-libcosim-"))
            try:
                build_fmu(integrator(), tmp)
                build_fmu(gain(), tmp)
                n = max(2, args.fmus)
                res = resolve(parse_scenario(scenario_text(n, tmp, 1e-3, args.chain_steps, coupling="jacobi"),
                                             source="<bench-chain>"))
                out["trivial_chain"] = measure(res, args.repeat)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
    out["libcosimpy"] = libcosim_version()
    out["cpu_count"] = os.cpu_count()
    out["python"] = platform.python_version()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
