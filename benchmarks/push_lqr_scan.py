"""Scan of the cascade's outer-loop LQR weights against pushes (docs/push-tuning.md).

Each candidate is the thesis's own design procedure of (5.4): the discrete LQR of the
pendulum-on-a-point-mass subsystems (4.15) with the integrator state, by
:func:`pyfmu_controllers.cascade_design.outer_gains`, with diagonal weights
Q = diag(q_angle, q_rate, q_position, q_velocity, q_integral), R = r (the same for q8 and q9),
optionally with the inner loop's poles of (4.22) moved from -22 to -p (K0 = p^2, K1 = 2 p).
Its gains go into a score variant over a base (default `sr-inverse`: its r0 retreat and SR
inverse) and `cosim score` runs the push axes (and any others) at the given levels. One JSON
line per candidate: weights, gains, the fastest closed-loop pole of the outer design
(|ln z| / Ts, rad/s), per axis the levels, successes, the largest level passed (every smaller
one passed too) and what the first failed level broke::

    nice python -m benchmarks.push_lqr_scan --grid coarse --out results/push-scan/coarse.jsonl
    nice python -m benchmarks.push_lqr_scan --candidate 1,1,150,10,50,0.1 --inner 22 \
        --axes push_px,push_mx --levels push_px=0.004,0.008 --out /tmp/one.jsonl

    python -m benchmarks.push_lqr_scan --table results/push-scan/coarse.jsonl   # markdown
    nice python -m benchmarks.push_lqr_scan --print-gains 1,150,150,10,50,1   # push-tuned's gains

A candidate on the command line is ``q_angle,q_rate,q_position,q_velocity,q_integral,r`` (the same
weights for both subsystems) or ``Q8_WEIGHTS/Q9_WEIGHTS``, six numbers each, for separate weights
of the (q8, rdd_y) and (q9, rdd_x) subsystems (4.12)/(4.14): ``--candidate 1,150,150,10,50,1/1,300,150,10,50,1``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import tempfile
from pathlib import Path

import numpy as np

PUSH_AXES = ["push_px", "push_mx", "push_py", "push_my"]
#: protocol 1's levels from 0.004 N s (step 0.002 to 0.02) and wider (the physical limit is
#: 0.15-0.24 N s): a largest level passed here is one of protocol 1's if it is <= 0.02
PUSH_LEVELS = [0.004, 0.006, 0.008, 0.010, 0.012, 0.014, 0.016, 0.018, 0.020, 0.025, 0.030, 0.040, 0.050]

BASE_NAMES = ("sr-inverse", "sr-only", "thesis")


def base_parameters(base: str) -> dict:
    """The parameters under a candidate's gains: the shipped score variants ``sr-inverse`` and
    ``thesis`` (cosim/score/variants.toml), or ``sr-only``: sr-inverse's singularity-robust
    inverse without its r0 retreat (r0 of 3.22)."""
    from cosim.score import shipped_variants

    shipped = {v.name: dict(v.parameters) for v in shipped_variants()}
    if base == "sr-only":
        return {k: x for k, x in shipped["sr-inverse"].items() if k != "cascade.q_r0[4]"}
    return shipped[base]


def grid(name: str) -> list[tuple]:
    """Named candidate grids (q_angle, q_rate, q_position, q_velocity, q_integral, r)."""
    if name == "coarse":
        out = []
        for r, qp, qv, qa in itertools.product([1.0, 0.1, 0.01], [15.0, 150.0, 1500.0],
                                               [1.0, 10.0, 100.0], [1.0, 100.0]):
            out.append((qa, 1.0, qp, qv, qp / 3.0, r))
        return out
    if name == "probe":  # one weight at a time moved from the thesis's (5.4) (1, 1, 15, 1, 5; R = 1)
        t = (1.0, 1.0, 15.0, 1.0, 5.0, 1.0)
        out = [t]
        for i, vals in ((0, (10.0, 100.0)), (1, (10.0, 100.0)), (2, (1.5, 150.0)), (3, (10.0, 100.0)),
                        (4, (0.1, 50.0)), (5, (3.0, 10.0, 30.0))):
            out += [t[:i] + (v,) + t[i + 1:] for v in vals]
        return out
    if name == "rate":  # the probe's winner: heavier pendulum-rate weight, with tool velocity/position
        return [(1.0, qr, qp, qv, qp / 3.0, 1.0) for qr in (3.0, 5.0, 10.0, 20.0, 30.0, 50.0)
                for qv in (1.0, 10.0, 30.0) for qp in (15.0, 150.0)]
    if name == "refine":  # around the rate grid's best (1, 50, 150, 10, 50; R = 1)
        return [(1.0, qr, qp, qv, qp / 3.0, 1.0) for qr in (50.0, 100.0) for qp in (150.0, 500.0)
                for qv in (10.0, 30.0)] + [(1.0, 50.0, 150.0, 10.0, 50.0, r) for r in (0.5, 2.0)]
    if name == "refine2":  # pendulum-rate weight beyond refine's 100
        return [(1.0, qr, 150.0, qv, 50.0, 1.0) for qr in (150.0, 200.0, 300.0) for qv in (10.0, 30.0)]
    if name == "position":  # heavier tool position (and velocity) weight, R = 1
        return [(1.0, 1.0, qp, qv, qp / 3.0, 1.0) for qp in (150.0, 500.0, 1500.0, 5000.0) for qv in (1.0, 10.0)]
    raise SystemExit(f"unknown grid {name!r} (probe, rate, refine, refine2, coarse, position)")


def parse_candidate(text: str) -> tuple:
    """``a,b,c,d,e,r`` (6 numbers, both subsystems) or ``q8 weights/q9 weights`` (12 numbers)."""
    parts = text.split("/")
    try:
        vals = [tuple(float(x) for x in part.split(",")) for part in parts]
    except ValueError:
        raise SystemExit(f"candidate {text!r}: expected numbers q_angle,q_rate,q_position,q_velocity,"
                         "q_integral,r (or two such groups q8/q9 separated by '/')") from None
    if len(parts) > 2 or any(len(v) != 6 for v in vals):
        raise SystemExit(f"candidate {text!r}: expected 6 numbers q_angle,q_rate,q_position,q_velocity,"
                         "q_integral,r, or two groups of 6 (q8/q9) separated by '/'")
    return vals[0] if len(vals) == 1 else vals[0] + vals[1]


def candidate_weights(c: tuple) -> dict:
    """The LQR weights of (4.16) of a candidate: 6 numbers for both subsystems, 12 for q8 then q9."""
    from pyfmu_controllers import cascade_design as cd

    if len(c) == 6:
        return cd.diagonal_weights(*c, source="scan")
    if len(c) != 12:
        raise ValueError(f"candidate {c!r}: expected 6 or 12 weights")
    w = {"q8": cd.diagonal_weights(*c[:6], source="scan")["q8"],
         "q9": cd.diagonal_weights(*c[6:], source="scan")["q9"]}
    cd.check_weights(w)
    return w


def design(c: tuple):
    from pyfmu_controllers import cascade_design as cd
    from pyfmu_controllers import weights as W

    w = candidate_weights(c)
    g = cd.outer_gains(w)
    ev = cd.closed_loop_eigenvalues(g)
    fastest = max(float(np.max(np.abs(np.log(e.astype(complex))))) / W.TS for e in ev.values())
    slowest = min(float(np.min(np.abs(np.log(e.astype(complex))))) / W.TS for e in ev.values())
    return g, fastest, slowest


def parameters(g: dict, base: str, inner: float | None) -> dict:
    p = base_parameters(base)
    p["cascade.k_q8[1..5]"] = [float(x) for x in g["q8"]]
    p["cascade.k_q9[1..5]"] = [float(x) for x in g["q9"]]
    if inner is not None:
        p["cascade.K0[1..6]"] = [inner * inner] * 6
        p["cascade.K1[1..6]"] = [2.0 * inner] * 6
    return p


def toml_value(v) -> str:
    """A parameter value as TOML (floats in full precision, repr of the float64)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, float) else str(v)


def gains_toml(c: tuple, base: str = "sr-inverse", q4: float | None = None) -> str:
    """``parameters = { ... }`` of a score variant: the base's parameters (q_r0[4] replaced by
    ``q4`` if given) and the candidate's k_q8, k_q9 of (4.16) in full precision (repr of the
    float64 of :func:`design`)."""
    p = parameters(design(c)[0], base, None)
    if q4 is not None:
        p["cascade.q_r0[4]"] = q4
    return "parameters = { " + ", ".join(f'"{k}" = {toml_value(v)}' for k, v in p.items()) + " }"


def table(recs: list[dict]) -> str:
    """Markdown: one row per scan record (weights, fastest outer pole, largest push passed per
    axis, the first failed level's cause per axis), in the order given."""
    axes = [ax for ax in PUSH_AXES if any(ax in r["axes"] for r in recs)]
    axes += sorted({ax for r in recs for ax in r["axes"]} - set(PUSH_AXES))  # e.g. elastic_joints
    extra = [("inner", "inner pole [rad/s]"), ("q_r0[4]", "q_r0[4] [rad]")]
    extra = [(k, h) for k, h in extra if any(r.get(k) is not None for r in recs)]
    head = ["q_angle", "q_rate", "q_position", "q_velocity", "q_integral", "R", "fastest pole [rad/s]"]
    head += [h for _, h in extra]
    out = ["| " + " | ".join(head + [f"{ax} [N s]" if ax in PUSH_AXES else ax for ax in axes]
                              + ["first failure"]) + " |",
           "|" + "---|" * (len(head) + len(axes) + 1)]
    for r in recs:
        c = r["candidate"]
        if c is None:
            cells = ["base"] * 6
        elif len(c) == 12:  # q8/q9 where they differ
            cells = [f"{a:g}" if a == b else f"{a:g}/{b:g}" for a, b in zip(c[:6], c[6:])]
        else:
            cells = [f"{x:g}" for x in c]
        cells.append("" if r.get("fastest_pole_rad_s") is None else f"{r['fastest_pole_rad_s']:.1f}")
        cells += ["" if r.get(k) is None else f"{r[k]:g}" for k, _ in extra]
        why = []
        for ax in axes:
            x = r["axes"].get(ax)
            cells.append("" if x is None else f"{x['largest_level_passed']}")
            if x is not None:
                bad = [(lv, w) for lv, ok, w in zip(x["levels"], x["success"], x["why"]) if not ok]
                if bad:
                    why.append(f"{ax[5:] if ax in PUSH_AXES else ax} {bad[0][0]:g}: {bad[0][1]}")
        out.append("| " + " | ".join(cells + ["; ".join(why)]) + " |")
    return "\n".join(out)


def _why(row: dict) -> str:
    if row["status"] != "ok":
        return f"diverged at {row.get('fail_time_s')}"
    out = []
    if not row["balanced"]:
        out.append(f"unbalanced ({row['final_pendulum_deflection_deg']:.1f} deg)")
    if not row["within_limits"]:
        v = json.loads(row["limit_violations"])[0]
        out.append(f"limit axis {v['axis']} {v['kind']} x{v['ratio']:.2f}")
    return ", ".join(out) or "ok"


def main(argv=None) -> int:
    from cosim.score import score
    from cosim.score.protocol import ScoreVariant

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid")
    ap.add_argument("--candidate", action="append", default=[])
    ap.add_argument("--base", default="sr-inverse", choices=BASE_NAMES,
                    help="parameters under the gains: sr-inverse (SR inverse + q_r0[4] = 1.35), "
                         "sr-only (SR inverse, r0 of 3.22), thesis")
    ap.add_argument("--inner", type=float, action="append", default=None,
                    help="inner-loop pole p (rad/s): K0 = p^2, K1 = 2p (default: thesis's 22)")
    ap.add_argument("--q4", type=float, action="append", default=None,
                    help="q_r0[4] of the cascade (rad) instead of the base's (repeatable)")
    ap.add_argument("--protocol", default=None,
                    help="a protocol of cosim score (default: protocol 1); e.g. 2 for its noise axes")
    ap.add_argument("--axes", default=",".join(PUSH_AXES))
    ap.add_argument("--levels", action="append", default=[], help="AXIS=v1,v2,...")
    ap.add_argument("--include-base", action="store_true", help="also score the base's own gains")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out")
    ap.add_argument("--print-gains", metavar="CANDIDATE",
                    help="only print the gains of one candidate (full precision) as the TOML of a "
                         "score variant's parameters over --base, and exit (cosim/score/variants.toml)")
    ap.add_argument("--table", nargs="+", metavar="JSONL",
                    help="only print the markdown table of earlier scans' JSON lines, and exit")
    a = ap.parse_args(argv)
    if a.table:
        try:
            print(table([json.loads(x) for f in a.table for x in Path(f).read_text().splitlines() if x.strip()]))
        except (OSError, ValueError) as e:
            ap.error(f"--table: {e}")
        return 0
    q4_max = float(np.deg2rad(120.0))  # Table A.1: |q4| <= 120 deg
    if a.workers < 1:
        ap.error(f"--workers must be >= 1, got {a.workers}")
    if any(not p > 0 for p in a.inner or []):
        ap.error(f"--inner: poles must be > 0 rad/s, got {a.inner}")
    if any(not abs(q) < q4_max for q in a.q4 or []):
        ap.error(f"--q4: q_r0[4] must be within Table A.1's |q4| < {q4_max:.4f} rad, got {a.q4}")
    if a.print_gains:
        if a.q4 and len(a.q4) > 1:
            ap.error("--print-gains takes at most one --q4")
        try:
            print(gains_toml(parse_candidate(a.print_gains), a.base, a.q4[0] if a.q4 else None))
        except ValueError as e:  # weights that are no LQR problem (cascade_design.check_weights)
            ap.error(f"--print-gains {a.print_gains}: {e}")
        return 0
    if not a.out:
        ap.error("--out is required (unless --print-gains)")

    cands = [parse_candidate(s) for s in a.candidate]
    if a.grid:
        cands += grid(a.grid)
    for c in cands:  # refuse weights that are no LQR problem before any run
        try:
            design(c)
        except ValueError as e:
            ap.error(f"candidate {','.join(f'{x:g}' for x in c)}: {e}")
    inners = a.inner or [None]
    axes = a.axes.split(",")
    levels = {ax: PUSH_LEVELS for ax in axes if ax in PUSH_AXES}
    for item in a.levels:
        try:
            ax, vals = item.split("=", 1)
            levels[ax] = [float(v) for v in vals.split(",")]
        except ValueError:
            ap.error(f"--levels {item!r}: expected AXIS=V1,V2,... with numbers")
        if ax in PUSH_AXES and any(not v >= 0 for v in levels[ax]):
            ap.error(f"--levels {item!r}: push impulses must be >= 0 N s")

    variants, meta = [], {}
    if a.include_base:
        name = f"base:{a.base}"
        variants.append(ScoreVariant(name=name, source="scan", key=name, parameters=base_parameters(a.base)))
        meta[name] = {"candidate": None, "inner": None, "base": a.base}
    for c, inner, q4 in itertools.product(cands, inners, a.q4 or [None]):
        g, fastest, slowest = design(c)
        name = (f"Q={list(c[:5])},R={c[5]:g}" if len(c) == 6 else
                f"Q8={list(c[:5])},R8={c[5]:g},Q9={list(c[6:11])},R9={c[11]:g}") + f",inner={inner},q4={q4}"
        params = parameters(g, a.base, inner)
        if q4 is not None:
            params["cascade.q_r0[4]"] = q4
        variants.append(ScoreVariant(name=name, source="scan", key=name, parameters=params))
        meta[name] = {"candidate": list(c), "inner": inner, "base": a.base, "q_r0[4]": q4,
                      "k_q8": [round(float(x), 6) for x in g["q8"]], "k_q9": [round(float(x), 6) for x in g["q9"]],
                      "fastest_pole_rad_s": round(fastest, 3), "slowest_pole_rad_s": round(slowest, 4)}

    import pyarrow.parquet as pq
    from dask.distributed import Client, LocalCluster

    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="push-scan-"))
    from cosim.score.protocol import ScoreError

    try:
        _run(a, variants, meta, axes, levels, tmp, score, pq, Client, LocalCluster)
    except ScoreError as e:  # a bad axis, protocol or level, named by cosim score
        ap.error(str(e))
    return 0


def _run(a, variants, meta, axes, levels, tmp, score, pq, Client, LocalCluster) -> None:
    with LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True) as cluster, \
            Client(cluster) as client, open(a.out, "a") as f:
        for n, v in enumerate(variants):
            rec = {"name": v.name, **meta[v.name], "axes": {}}
            for axis in axes:
                res = score([v], protocol=a.protocol, axes=[axis],
                            levels={k: x for k, x in levels.items() if k == axis},
                            out_dir=tmp / f"{n}-{axis}", client=client, quiet=True, plots=False)
                ax = res["variants"][0]["axes"][0]
                runs = sorted(pq.read_table(res["results"]).to_pylist(), key=lambda r: r["sample"])
                assert len(runs) == len(ax["levels"])
                rec["axes"][axis] = {
                    "levels": ax["levels"], "success": ax["success"],
                    "largest_level_passed": ax["largest_level_passed"],
                    "fraction_of_physical_limit": ax.get("fraction_of_physical_limit"),
                    "why": [_why(r) for r in runs],
                    "min_elbow_deg": [r.get("min_elbow_deg") for r in runs],
                    "final_tool_position_error_mm": [r.get("final_tool_position_error_mm") for r in runs],
                    "final_pendulum_deflection_deg": [r.get("final_pendulum_deflection_deg") for r in runs]}
            f.write(json.dumps(rec) + "\n")
            f.flush()
            print(rec["name"], meta[v.name].get("fastest_pole_rad_s"),
                  {k: x["largest_level_passed"] for k, x in rec["axes"].items()}, flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
