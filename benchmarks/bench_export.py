"""Fused loop against the master on the separate FMUs (`cosim bench export`).

Prints one JSON object; both figures come from this run, on the same scenario and the same
recorded variables, best of ``--repeat`` alternating runs:

- ``separate_us_per_step`` / ``separate_real_time_factor``: ``cosim.master`` (its C stepping
  kernel) on the scenario's separate FMUs, Gauss-Seidel (what `cosim run` does);
- ``fused_us_per_step`` / ``fused_real_time_factor``: the same master on the one FMU that
  ``cosim export SCENARIO --fmu`` makes of all components (one fmi2GetReal of the recorded
  variables and one fmi2DoStep per step; the exchange runs inside the FMU);
- ``ratio``: fused / separate real-time factor (goal: at least 1.3);
- ``fused3_us_per_step`` / ``fused3_real_time_factor`` / ``ratio_fmi3``: the same for the
  FMI 3.0 fused FMU (``--fmu --fmi 3``: fmi3GetFloat64 and fmi3DoStep), and
  ``fmi3_over_fmi2``: its real-time factor over the FMI 2.0 fused FMU's;
- ``fmpy_fused_real_time_factor``: the fused FMU in ``fmpy.simulate_fmu`` (fmpy's Python
  CS loop, for scale: what a Python importer gets);
- ``bit_identical``: whether the master runs (separate, fused FMI 2, fused FMI 3) recorded
  exactly the same numbers;
- ``fused_build_seconds``: generating and compiling the fused FMU (FMI 2);
- ``c_driver_us_per_step``: the fused FMU (FMI 2) stepped by ``benchmarks/fused_steps.c``, a
  C program that only instantiates, initializes and calls fmi2DoStep (best of ``--repeat``):
  the FMU's own compute, the floor under any importer and any sweep run;
  ``c_driver_limit_runs_per_s_2_cores`` = 2 / (its seconds per run of the scenario), the
  most runs per second two cores can give while the generated code stays as it is;
  ``c_driver_bit_identical``: its values after the last step equal the master's last row;
- ``instructions_per_step`` (with ``--callgrind``): the C driver's instructions per fmi2DoStep
  under ``valgrind --tool=callgrind`` (the difference of a 3000- and a 1000-step run over 2000),
  which, unlike seconds, reproduces on another machine with the same binary.

Usage: ``python benchmarks/bench_export.py [--scenario thesis-stabilization]
[--fmu-dir build/fmus] [--repeat 5] [--callgrind]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path


def c_driver_run(fmu: Path, steps: int, h: float, names: list[str], callgrind: bool = False):
    """One run of the C driver on ``fmu`` (FMI 2 CS) reading the Real variables ``names`` at the
    end: its JSON, plus ``instructions`` under callgrind (then no timing figure is meaningful)."""
    from c_harness import compile_harness
    from fmpy import extract, read_model_description

    md = read_model_description(str(fmu))
    by_name = {v.name: v.valueReference for v in md.modelVariables if v.type == "Real"}
    ident = md.coSimulation.modelIdentifier
    d = Path(extract(str(fmu)))
    try:
        cmd = [str(compile_harness("fused_steps")), str(d / "binaries" / "linux64" / f"{ident}.so"), ident, md.guid,
               (d / "resources").as_uri(), str(steps), repr(h)] + [str(by_name[n]) for n in names]
        if callgrind:
            cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null"] + cmd
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if p.returncode:
            raise RuntimeError(f"{cmd[0]} exited with {p.returncode}: {p.stderr.strip()}")
        out = json.loads(p.stdout)
        if callgrind:
            out["instructions"] = int(re.search(r"Collected\s*:\s*(\d+)", p.stderr).group(1))
        return out
    finally:
        shutil.rmtree(d, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="thesis-stabilization")
    ap.add_argument("--fmu-dir", default="build/fmus")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--callgrind", action="store_true",
                    help="also count the C driver's instructions per step under valgrind")
    a = ap.parse_args()
    if a.repeat < 1:
        ap.error(f"--repeat must be >= 1, got {a.repeat}")
    if a.callgrind and not shutil.which("valgrind"):
        ap.error("--callgrind needs valgrind on PATH (Debian: apt-get install valgrind)")
    if not shutil.which("gcc"):
        ap.error("the C driver (benchmarks/fused_steps.c) needs gcc on PATH")

    import numpy as np
    from fmpy import read_model_description, simulate_fmu

    from cosim.export.fused import build_fused
    from cosim.master import Master
    from cosim.scenario import FmuSpec, load_scenario, resolve

    s = load_scenario(a.scenario)
    resolved = resolve(s, fmu_dir=a.fmu_dir)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        fmu = build_fused(resolved, Path(tmp) / "fused.fmu")
        build_s = time.perf_counter() - t0
        fmu3 = build_fused(resolved, Path(tmp) / "fused3.fmu", fmi_version=3)
        rec = [(("fused", f"{f}.{v}"), k) for (f, v), k in s.record]

        def alone(path):
            return resolve(dataclasses.replace(s, fmus={"fused": FmuSpec("fused", str(path))},
                                               connections=[], record=rec, metrics={}))

        r_fused, r_fused3 = alone(fmu), alone(fmu3)
        # the same recorded variables in both runs (no metric signals)
        r_sep = dataclasses.replace(resolved, scenario=dataclasses.replace(s, metrics={}))
        sep, fus, fus3 = [], [], []
        for _ in range(a.repeat):
            res_s = Master(r_sep).run()
            sep.append(res_s.loop_seconds / res_s.steps)
            res_f = Master(r_fused).run()
            fus.append(res_f.loop_seconds / res_f.steps)
            res_f3 = Master(r_fused3).run()
            fus3.append(res_f3.loop_seconds / res_f3.steps)
        same = all(np.array_equal(r.get("fused." + n), res_s.get(n))
                   for r in (res_f, res_f3) for n in res_s.names)
        real = {v.name for v in read_model_description(str(fmu)).modelVariables if v.type == "Real"}
        names = [n[len("fused."):] for n in res_f.names if n[len("fused."):] in real]
        drv = [c_driver_run(fmu, res_f.steps, s.step_size, names) for _ in range(a.repeat)]
        last = np.array([res_f.get("fused." + n)[-1] for n in names])
        drv_same = all(np.array_equal(np.array(r["final"]), last) for r in drv)
        if a.callgrind:
            lo, hi = (c_driver_run(fmu, k, s.step_size, [], callgrind=True)["instructions"] for k in (1000, 3000))
        t0 = time.perf_counter()
        simulate_fmu(str(fmu), stop_time=s.stop_time, step_size=s.step_size,
                     output_interval=s.step_size, output=[n for n in res_s.names])
        fmpy_s = time.perf_counter() - t0
    h = s.step_size
    us_s, us_f, us_f3 = 1e6 * min(sep), 1e6 * min(fus), 1e6 * min(fus3)
    us_c = min(r["us_per_step"] for r in drv)
    out = {
        "scenario": s.name,
        "steps": res_s.steps,
        "recorded_variables": len(res_s.names),
        "loop": res_s.loop,
        "separate_us_per_step": round(us_s, 3),
        "fused_us_per_step": round(us_f, 3),
        "separate_real_time_factor": round(h * 1e6 / us_s, 1),
        "fused_real_time_factor": round(h * 1e6 / us_f, 1),
        "ratio": round(us_s / us_f, 3),
        "fused3_us_per_step": round(us_f3, 3),
        "fused3_real_time_factor": round(h * 1e6 / us_f3, 1),
        "ratio_fmi3": round(us_s / us_f3, 3),
        "fmi3_over_fmi2": round(us_f / us_f3, 3),
        "fmpy_fused_real_time_factor": round((s.stop_time - s.start_time) / fmpy_s, 1),
        "bit_identical": bool(same),
        "fused_build_seconds": round(build_s, 2),
        "c_driver_us_per_step": round(us_c, 3),
        "c_driver_limit_runs_per_s_2_cores": round(2 / (us_c * 1e-6 * res_f.steps), 2),
        "c_driver_bit_identical": bool(drv_same),
        "repeat": a.repeat,
    }
    if a.callgrind:
        out["instructions_per_step"] = round((hi - lo) / 2000)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
