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
- ``fused_build_seconds``: generating and compiling the fused FMU (FMI 2).

Usage: ``python benchmarks/bench_export.py [--scenario thesis-stabilization]
[--fmu-dir build/fmus] [--repeat 5]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="thesis-stabilization")
    ap.add_argument("--fmu-dir", default="build/fmus")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()

    import numpy as np
    from fmpy import simulate_fmu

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
        t0 = time.perf_counter()
        simulate_fmu(str(fmu), stop_time=s.stop_time, step_size=s.step_size,
                     output_interval=s.step_size, output=[n for n in res_s.names])
        fmpy_s = time.perf_counter() - t0
    h = s.step_size
    us_s, us_f, us_f3 = 1e6 * min(sep), 1e6 * min(fus), 1e6 * min(fus3)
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
        "repeat": a.repeat,
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
