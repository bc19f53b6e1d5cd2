"""Wall time and peak memory of the swing-up pipeline (chapter 3), per stage.

Prints one JSON object. Each measured run is a fresh process (so that ``peak_memory_mb``,
ru_maxrss, belongs to that run alone) executing ``cosim trajectory --json --quiet``:

- ``cartesian_n80``: step 1 (Table 3.2);
- ``pipeline_n80``: steps 1-3 at N = 80;
- ``pipeline_n2001``: steps 1-3 with the refinement 80 -> 400 -> 2001, with every stage's
  build and solve seconds and IPOPT iterations.

References measured in the same run, for ratios that do not depend on the machine's speed
(step 3 at N = 80 from the same step-2 guess, same IPOPT options):

- ``auto_derivatives_n80``: the same NLP with CasADi's own Jacobian/Hessian of the MX graph
  instead of the assembled block-diagonal ones;
- ``thesis_formulation_n80``: the thesis's variables (3.24), x_s and tau only, with the explicit
  forward dynamics (2.43) in the trapezoidal defects (3.11).

Usage: ``python benchmarks/bench_trajectory.py [--nodes 2001] [--no-references]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

GOALS = {"pipeline_n2001_seconds": 30.0, "pipeline_n2001_memory_mb": 1024.0, "step3_n80_seconds": 2.0}


def _run(cmd: list[str]) -> dict:
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    try:
        out = json.loads(proc.stdout)
    except json.JSONDecodeError:
        return {"error": f"exit {proc.returncode}", "stderr": proc.stderr[-2000:], "process_seconds": wall}
    out["process_seconds"] = wall  # including interpreter start and imports
    return out


def _cosim(*args: str) -> dict:
    return _run([sys.executable, "-m", "cosim.cli", "trajectory", "--json", "--quiet", *args])


def _summary(d: dict) -> dict:
    keep = ("status", "objective", "iterations", "constraint_violation", "n_variables", "solve_seconds",
            "total_seconds", "process_seconds", "peak_memory_mb", "qd_ratio_max", "tau_ratio_max", "error")
    out = {k: d[k] for k in keep if k in d}
    if "stages" in d:
        out["stages"] = [{k: s.get(k) for k in ("stage", "n_nodes", "iterations", "objective", "build_seconds",
                                                "solve_seconds", "seconds", "constraint_violation")
                          if s.get(k) is not None} for s in d["stages"]]
    return out


def reference(name: str) -> dict:
    """One reference solve of step 3 at N = 80 (run in a subprocess by main)."""
    import resource

    import casadi as ca
    import numpy as np

    from sip_physics import system
    from sip_physics.parameters import load_parameter_set
    from pyfmu_controllers import ik_guess, ocp_common, ocp_full
    from pyfmu_controllers.ocp_cartesian import solve_cartesian

    pset = load_parameter_set()
    guess = ik_guess.convert(solve_cartesian(pset), pset)
    n = 80
    ours = ocp_full.FullOCP(pset, n)
    opts = ocp_common.ipopt_options(False, dict(ocp_full.FULL_IPOPT))
    t0 = time.perf_counter()
    if name == "auto_derivatives_n80":
        solver = ca.nlpsol("auto", "ipopt", ours.nlp, opts)
        args = dict(x0=ours.pack(guess), lbx=ours.lbx, ubx=ours.ubx, lbg=0, ubg=0)
    elif name == "thesis_formulation_n80":
        x, u = ca.SX.sym("x", 18), ca.SX.sym("u", 7)
        fs = ca.Function("f_s", [x, u], [system.state_derivative(x, u, ca.SX.zeros(2), pset.params, friction=False)])
        y = ca.MX.sym("y", 25 * n)
        Y = ca.reshape(y, 25, n)
        X, U = Y[:18, :], Y[18:, :]
        F = fs.map(n, "thread", 2)(X, U)
        half_dt = ca.DM(np.tile(np.diff(ours.t) / 2, (18, 1)))
        g = ca.vec(X[:, 1:] - X[:, :-1] - half_dt * (F[:, 1:] + F[:, :-1]))
        keep = np.r_[0:18, 27:34]  # drop the accelerations from our per-node layout
        W, c = ours.Wd[keep].T.ravel(), ours.c[keep].T.ravel()
        f = 0.5 * ca.dot(ca.DM(W), (y - ca.DM(c)) ** 2)
        solver = ca.nlpsol("thesis", "ipopt", {"x": y, "f": f, "g": g}, opts)
        args = dict(x0=np.vstack([guess.q, guess.qd, guess.tau]).T.ravel(),
                    lbx=ours.lbx.reshape(n, 34)[:, keep].ravel(), ubx=ours.ubx.reshape(n, 34)[:, keep].ravel(),
                    lbg=0, ubg=0)
    else:
        raise SystemExit(f"unknown reference {name}")
    build = time.perf_counter() - t0
    t1 = time.perf_counter()
    sol = solver(**args)
    st = solver.stats()
    return {"status": st["return_status"], "iterations": st["iter_count"], "objective": float(sol["f"]),
            "n_variables": int(sol["x"].numel()), "build_seconds": build,
            "solve_seconds": time.perf_counter() - t1,
            "peak_memory_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=2001)
    ap.add_argument("--no-references", action="store_true")
    ap.add_argument("--reference", help=argparse.SUPPRESS)  # internal: run one reference
    a = ap.parse_args()
    if a.reference:
        print(json.dumps(reference(a.reference)))
        return 0

    result = {"machine": {"cpus": os.cpu_count(), "load_average_start": list(os.getloadavg())}, "stages": {}}
    st = result["stages"]
    st["cartesian_n80"] = _summary(_cosim("--stage", "cartesian"))
    st["pipeline_n80"] = _summary(_cosim("--stage", "full", "--nodes", "80"))
    st[f"pipeline_n{a.nodes}"] = _summary(_cosim("--stage", "full", "--nodes", str(a.nodes)))
    if not a.no_references:
        refs = {name: _run([sys.executable, __file__, "--reference", name])
                for name in ("auto_derivatives_n80", "thesis_formulation_n80")}
        result["references"] = refs
        ours80 = [s for s in st["pipeline_n80"].get("stages", []) if s["stage"] == "full"]
        if ours80:
            ours_s = ours80[0]["solve_seconds"] + ours80[0]["build_seconds"]
            result["ratios_to_ours_step3_n80"] = {
                name: (r["solve_seconds"] + r["build_seconds"]) / ours_s for name, r in refs.items() if "solve_seconds" in r}
    result["machine"]["load_average_end"] = list(os.getloadavg())
    big = st[f"pipeline_n{a.nodes}"]
    step3_80 = [s for s in st["pipeline_n80"].get("stages", []) if s["stage"] == "full"]
    result["goals"] = {
        "pipeline_seconds": big.get("total_seconds"), "pipeline_seconds_goal": GOALS["pipeline_n2001_seconds"],
        "pipeline_memory_mb": big.get("peak_memory_mb"), "pipeline_memory_mb_goal": GOALS["pipeline_n2001_memory_mb"],
        "step3_n80_seconds": (step3_80[0]["solve_seconds"] + step3_80[0]["build_seconds"]) if step3_80 else None,
        "pipeline_n80_seconds": st["pipeline_n80"].get("total_seconds"),
        "step3_n80_seconds_goal": GOALS["step3_n80_seconds"]}
    print(json.dumps(result, indent=1))
    return 0 if all("error" not in v for v in st.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
