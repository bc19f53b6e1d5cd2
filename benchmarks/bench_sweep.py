"""Benchmark: runs per second of the default scenario (thesis-stabilization, 10 s) through the
sweep path (cosim.sweep.run_sweep: Dask LocalCluster, pooled FMU instances, Parquet rows),
with 1 and with 2 worker processes in the same run, and the scaling efficiency
rps(2) / (2 rps(1)). The reference: the same runs in this process, one after another, with
a fresh master and fresh FMU instances each (what `cosim run` does, minus the file output).

    python benchmarks/bench_sweep.py [--runs N]     # or: cosim bench sweep

Goals (issue 9, this 2-core machine): 1000 runs in under 120 s with 2 workers; efficiency
>= 85 %. The machine is shared: the JSON reports the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=int(os.environ.get("BENCH_SWEEP_RUNS", 120)),
                    help="runs per configuration (default 120)")
    args = ap.parse_args()
    os.chdir(ROOT)
    from distributed import Client, LocalCluster

    from cosim.master import Master
    from cosim.scenario import load_scenario, resolve
    from cosim.sweep import load_spec, run_sweep, read_results

    load0 = os.getloadavg()
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    spec_file = tmp / "bench.toml"
    spec_file.write_text(f'name = "bench"\nbase = "thesis-stabilization"\n'
                         f'design = "monte-carlo"\nruns = {args.runs}\n')
    spec = load_spec(spec_file)

    # reference: in-process, fresh instances per run (cosim run's path without files)
    res = resolve(load_scenario("thesis-stabilization"))
    n_ref = max(3, min(10, args.runs // 10))
    Master(res).run()  # warm: kernel compiled, files cached
    t = time.perf_counter()
    for _ in range(n_ref):
        Master(res).run()
    ref_rps = n_ref / (time.perf_counter() - t)

    out = {"runs_per_config": args.runs, "scenario": "thesis-stabilization (10 s, 10000 steps)",
           "reference_runs_per_s_in_process_fresh_instances": round(ref_rps, 3)}
    for n in (1, 2):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0")
        client = Client(cluster)
        try:
            t = time.perf_counter()
            d = run_sweep(spec, tmp / f"w{n}", client=client, quiet=True)
            el = time.perf_counter() - t
        finally:
            client.close()
            cluster.close()
        rows = read_results(d).to_pylist()
        ok = sum(r["status"] == "ok" for r in rows)
        out[f"runs_per_s_{n}_worker{'s' if n > 1 else ''}"] = round(len(rows) / el, 3)
        out[f"seconds_{n}_worker{'s' if n > 1 else ''}"] = round(el, 2)
        out[f"ok_rows_{n}"] = ok
        cpu = sum(r["cpu_seconds"] for r in rows) / len(rows)
        out[f"worker_cpu_seconds_per_run_{n}"] = round(cpu, 4)
    r1, r2 = out["runs_per_s_1_worker"], out["runs_per_s_2_workers"]
    out["scaling_efficiency"] = round(r2 / (2 * r1), 3)
    out["projected_seconds_1000_runs_2_workers"] = round(1000 / r2, 1)
    out["ratio_1_worker_vs_in_process_reference"] = round(r1 / ref_rps, 3)
    # what 1000 runs cost on 2 unshared cores: the workers' CPU time per run (not inflated by
    # other processes on a shared machine) / 2 workers; the driver's own work not included
    cpu2 = out["worker_cpu_seconds_per_run_2"]
    out["projected_seconds_1000_runs_2_idle_cores"] = round(1000 * cpu2 / 2, 1)
    out["goal_1000_runs_under_120_s"] = 1000 / r2 < 120
    out["goal_efficiency_85_percent"] = out["scaling_efficiency"] >= 0.85
    out["loadavg_before"] = [round(x, 2) for x in load0]
    out["loadavg_after"] = [round(x, 2) for x in os.getloadavg()]
    out["cpu_count"] = os.cpu_count()
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
