"""Controller FMU benchmark: microseconds per FMI call of each controller FMU, timed in C.

Prints one JSON object. For each controller FMU (Sensors, CascadeStabilizer, Supervisor,
Disturbance, SwingUpLQR, SwingUpLQRExperiment), over ``--steps`` communication steps of 1 ms
after ``--warmup`` steps, with sensible inputs (angles near (3.22) or along the swing-up
trajectory, velocities +-1 rad/s, torques +-20 N m, the supervisor's ``finished`` switching on):

- ``do_step_us``: one ``fmi2DoStep(t, 1 ms)``; ``get_outputs_us``: one ``fmi2GetReal`` of all
  outputs (after the inputs were set, so the outputs are evaluated); ``set_inputs_us``: one
  ``fmi2SetReal`` of all inputs; ``sample_us``: the three together — each as median, mean,
  99th and 99.9th percentile and maximum (the worst case), timed per call with CLOCK_MONOTONIC
  in ``benchmarks/controller_calls.c`` (dlopen, no Python in the loop). Every 2100 steps the
  instance is rewound (fmi2SetFMUstate, untimed) so that the TVLQRs sweep their 2001 table rows
  again rather than holding the last;
- the reference measured in the same run: the same sequence on the FMU's generated CasADi
  functions alone (``bare_out_us``, ``bare_update_us``: sources/<id>_model.c linked into the
  harness, no FMI runtime), and the ratios FMI / bare (what the runtime adds); the two runs'
  output checksums must agree (``checksums_agree``);
- the goal: worst case (max of do_step and get_outputs over all runs) under 50 us.
  ``worst_case_best_run_us`` is the smallest per-run maximum: on a shared, non-real-time
  machine a single preemption shows as one run's maximum, a slow code path in every run.
  ``null_interval_us`` times an empty interval once per step in the same loop: its maximum is
  the platform's jitter (interrupts, preemption, a hypervisor) that any call's maximum can
  include; ``cold_do_step_us`` / ``cold_get_outputs_us``: 200 further steps each after a 16 MiB
  buffer was written (L1 and L2 evicted, as by a plant FMU between two controller calls): the
  generated code is branch-free, so its cold-cache time is its own worst case. With
  ``--realtime`` the harness runs under SCHED_FIFO where permitted.

Usage: python benchmarks/bench_controllers.py [--steps 20000] [--warmup 2000] [--repeat 3] [--realtime]
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fmpy import extract, read_model_description  # noqa: E402

from fmu_catalog.build import build_all  # noqa: E402
from sip_physics.parameters import load_parameter_set  # noqa: E402

CONTROLLERS = ("Sensors", "CascadeStabilizer", "Supervisor", "Disturbance", "SwingUpLQR", "SwingUpLQRExperiment")
WORK = ROOT / "build" / "bench"
HARNESS = ROOT / "benchmarks" / "controller_calls.c"
RUNTIME = ROOT / "fmu_build" / "runtime"
EPISODE = 2100  # steps between rewinds: past the 2001 table rows and t1 = 2 s
GOAL_US = 50.0
CFLAGS = ["-O2", "-std=c99"]


def _fmi_harness() -> Path:
    exe = WORK / "controller_calls"
    if not exe.exists() or exe.stat().st_mtime < HARNESS.stat().st_mtime:
        subprocess.run(["gcc", *CFLAGS, "-o", str(exe), str(HARNESS), "-I", str(RUNTIME), "-ldl", "-lm"], check=True)
    return exe


def _bare_harness(ident: str, sources: Path) -> Path:
    """The harness linked with the FMU's generated model code (same -O2 as the FMU build)."""
    exe = WORK / f"controller_calls_bare_{ident}"
    subprocess.run(["gcc", *CFLAGS, "-DBARE", "-o", str(exe), str(HARNESS), str(sources / f"{ident}_model.c"),
                    str(sources / "model.c"), "-I", str(sources), "-lm"], check=True)
    return exe


def _input_rows(md, table: np.ndarray | None, n: int, seed: int) -> np.ndarray:
    """n rows of inputs by name (row k is used at t_k = k ms within an episode)."""
    rng = np.random.default_rng(seed)
    q0 = load_parameter_set().q0
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    U = np.zeros((n, len(inputs)))
    for k in range(n):
        row = table[min(k, len(table) - 1)] if table is not None else None
        for j, v in enumerate(inputs):
            base, _, idx = v.name.partition("[")
            i = int(idx[:-1]) - 1 if idx else 0
            if base in ("q", "q_meas"):  # TVLQR: along the trajectory; else robot at (3.22), pendulum upright
                centre = row[i] if row is not None else (q0[i] if i < 7 else 0.0)
                amp = 0.2 if (i < 7 or row is not None) else 0.04
                U[k, j] = centre + rng.uniform(-amp, amp)
            elif base in ("qd", "qd_meas"):
                U[k, j] = (row[9 + i] if row is not None else 0.0) + rng.uniform(-1, 1)
            elif base in ("tau_su", "tau_cart"):
                U[k, j] = rng.uniform(-20, 20)
            elif base == "finished":
                U[k, j] = float(k >= 20)
            elif base == "enable":
                U[k, j] = float(k >= 20)
            else:
                raise ValueError(f"no input rule for {v.name}")
    return U


def _table(unzipdir: Path, ident: str) -> np.ndarray | None:
    path = unzipdir / "resources" / f"{ident}.bin"
    if not path.exists():
        return None
    raw = path.read_bytes()
    return np.frombuffer(raw[16:], dtype="<f8").reshape(-1, 151)


def _run(cmd: list[str]) -> dict:
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}")
    return json.loads(r.stdout)


def _merge(runs: list[dict]) -> dict:
    """Per-call statistics over repeated runs: median of the medians, the worst percentiles
    and maxima, and each run's maximum."""
    return {"median": float(np.median([r["median"] for r in runs])),
            "mean": round(float(np.mean([r["mean"] for r in runs])), 4),
            "p99": max(r["p99"] for r in runs), "p999": max(r["p999"] for r in runs),
            "max": max(r["max"] for r in runs), "max_per_run": [r["max"] for r in runs]}


def bench_one(fmu: Path, steps: int, warmup: int, seed: int, repeat: int, rt: bool) -> dict:
    md = read_model_description(str(fmu))
    ident = md.coSimulation.modelIdentifier
    d = Path(extract(str(fmu)))
    try:
        table = _table(d, ident)
        U = _input_rows(md, table, EPISODE, seed)
        vr_u = [v.valueReference for v in md.modelVariables if v.causality == "input"]
        vr_y = [v.valueReference for v in md.modelVariables if v.causality == "output"]
        spec = d / "bench_spec.txt"
        lines = [f"{len(vr_u)} {len(vr_y)} {len(U)} {1e-3!r} 0.0", " ".join(map(str, vr_u)), " ".join(map(str, vr_y))]
        lines += [" ".join(repr(float(x)) for x in row) for row in U] if vr_u else ["" for _ in U]
        spec.write_text("\n".join(lines) + "\n")
        args = [str(spec), str(steps), str(warmup), str(EPISODE)] + (["rt"] if rt else [])
        lib = d / "binaries" / "linux64" / f"{ident}.so"
        data = d / "resources" / f"{ident}.bin"
        fmi_exe, bare_exe = _fmi_harness(), _bare_harness(ident, d / "sources")
        fmi, bare = [], []
        for _ in range(repeat):  # alternate, so that both see the same machine load
            fmi.append(_run([str(fmi_exe), str(lib), md.guid, (d / "resources").as_uri(), *args]))
            bare.append(_run([str(bare_exe), str(data) if data.exists() else "-", "-", "-", *args]))
    finally:
        shutil.rmtree(d, ignore_errors=True)
    out = {"n_inputs": len(vr_u), "n_outputs": len(vr_y),
           "n_states": len([v for v in md.modelVariables if v.causality == "local"])}
    for key in ("do_step_us", "get_outputs_us", "set_inputs_us", "sample_us", "null_interval_us",
                "cold_do_step_us", "cold_get_outputs_us"):
        out[key] = _merge([r[key] for r in fmi])
    out["bare_out_us"] = _merge([r["out_us"] for r in bare])
    out["bare_update_us"] = _merge([r["update_us"] for r in bare])
    for key, fmi_key, bare_key in (("ratio_get_outputs_vs_bare_out", "get_outputs_us", "bare_out_us"),
                                   ("ratio_do_step_vs_bare_update", "do_step_us", "bare_update_us")):
        out[key] = round(out[fmi_key]["median"] / max(out[bare_key]["median"], 1e-3), 2)
    per_run = [max(r["do_step_us"]["max"], r["get_outputs_us"]["max"]) for r in fmi]
    out["worst_case_us"] = max(per_run)
    out["worst_case_best_run_us"] = min(per_run)  # a one-off preemption does not repeat
    out["meets_goal"] = out["worst_case_us"] < GOAL_US
    out["meets_goal_best_run"] = out["worst_case_best_run_us"] < GOAL_US
    out["checksums_agree"] = all(f["checksum"] == b["checksum"] for f, b in zip(fmi, bare))
    out["realtime"] = all(r["realtime"] for r in fmi)
    out["timer_overhead_us"] = fmi[0]["timer_overhead_us"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--warmup", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3, help="runs per FMU (maxima are reported per run)")
    ap.add_argument("--realtime", action="store_true",
                    help="time under SCHED_FIFO with locked memory where permitted (a fraction of a second per run)")
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "build" / "fmus")
    a = ap.parse_args()
    WORK.mkdir(parents=True, exist_ok=True)
    paths = build_all(a.fmu_dir, names=list(CONTROLLERS), progress=lambda m: print(m, file=sys.stderr))
    fmus = {p.stem: p for p in paths}
    results = {name: bench_one(fmus[name], a.steps, a.warmup, seed, a.repeat, a.realtime)
               for seed, name in enumerate(CONTROLLERS)}
    out = {
        "steps": a.steps, "warmup": a.warmup, "repeat": a.repeat, "step_size_s": 1e-3,
        "realtime": all(r["realtime"] for r in results.values()),
        "machine": {"cpu": platform.processor() or platform.machine(), "python": platform.python_version()},
        "controllers": results,
        "worst_case_us": max(r["worst_case_us"] for r in results.values()),
        "worst_case_best_run_us": max(r["worst_case_best_run_us"] for r in results.values()),
        "platform_jitter_max_us": max(r["null_interval_us"]["max"] for r in results.values()),
        "all_meet_goal": all(r["meets_goal"] for r in results.values()),
        "all_meet_goal_best_run": all(r["meets_goal_best_run"] for r in results.values()),
        "goals": {"worst_case_us": f"< {GOAL_US:g} (max over the steps of fmi2DoStep and of fmi2GetReal(all outputs))"},
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
