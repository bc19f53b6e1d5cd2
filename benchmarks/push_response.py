"""Tool excursion and recovery time after one push (docs/push-tuning.md).

Runs thesis-stabilization with the pulses of (5.3) replaced by ONE push on the rod end
(50 ms at 3.5 s, the protocol's push) along a direction, with a variant's cascade parameters,
and reports from the recorded plant.r (tool attachment point) and q:

- ``tool_excursion_mm``: max |r(t) - r_ref(t)| from the push on (Euclidean), r_ref the same
  run without the push (the tool still drifts toward r0 after the hand-over, and by the limit
  cycle: that motion is not the push's); ``recovery_time_s``: the earliest time after the push
  from which on |r - r_ref| stays within ``--tol-mm`` (default 5 mm) to the end of the run,
  minus the push time (null if it never settles);
- ``error_to_r0_at_push_mm``, ``max_error_to_r0_after_push_mm``, ``final_error_to_r0_mm``:
  |r - r0_cascade|, r0_cascade = FK(q_r0) of the variant (the retreated r0 for sr-inverse);
  ``tool_peak_speed_m_s``: max |rd| after the push (finite differences of r at 1 ms);
  ``qd_peak_over_limit``: max |qd_i| / qd_max,i after the push, joints 1-7 (Table A.1);
- ``pendulum_max_deg``: max |q8|, |q9| after the push; ``min_elbow_deg``: min |q4| after it;
- ``limit_violations`` of the run's metrics (Table A.1).

    nice python -m benchmarks.push_response --variant push-tuned --direction=+x --impulse 0.008
    nice python -m benchmarks.push_response --variant push-tuned --direction=-y --impulse 0.016
"""

from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from .push_lqr_scan import toml_value

T_PUSH = 3.5
DURATION = 0.05


def scenario_text(cascade: dict, direction: str, impulse: float, stop_time: float) -> str:
    F = impulse / DURATION
    sign = 1.0 if direction[0] == "+" else -1.0
    fx = [sign * F, 0.0] if direction[1] == "x" else [0.0, 0.0]
    fy = [sign * F, 0.0] if direction[1] == "y" else [0.0, 0.0]
    casc = ", ".join(f'"{k}" = {toml_value(v)}' for k, v in cascade.items())
    return (f'extends = "thesis-stabilization"\nname = "push-response"\nstop_time = {stop_time}\n'
            f'[fmus.cascade]\nparameters = {{ {casc} }}\n'
            f'[fmus.disturbance]\nparameters = {{ "t_start[1..2]" = [{T_PUSH}, {stop_time + 1.0}], '
            f'"duration[1..2]" = [{DURATION}, {DURATION}], "F_x[1..2]" = {toml_value(fx)}, '
            f'"F_y[1..2]" = {toml_value(fy)} }}\n')


def response(cascade: dict, direction: str, impulse: float, stop_time: float = 20.0,
             tol_mm: float = 5.0) -> dict:
    from cosim.results import run_scenario
    from pyfmu_controllers.cascade_design import start_position
    from sip_physics.parameters import load_parameter_set

    tmp = Path(tempfile.mkdtemp(prefix="push-response-"))
    runs = {}
    for key, imp in (("push", impulse), ("ref", 0.0)):
        f = tmp / f"push-response-{key}.toml"
        f.write_text(scenario_text(cascade, direction, imp, stop_time))
        runs[key] = run_scenario(f, out_dir=tmp / key, quiet=True, plots=False)
    res, s, s_ref = runs["push"], runs["push"].series, runs["ref"].series
    t = s.time
    if not np.array_equal(t, s_ref.time):
        raise RuntimeError("push_response: the run with and the run without the push have different time grids")
    r = np.column_stack([s.get(f"plant.r[{i}]") for i in (1, 2, 3)])
    r_ref = np.column_stack([s_ref.get(f"plant.r[{i}]") for i in (1, 2, 3)])
    q = np.column_stack([s.get(f"plant.q[{i}]") for i in range(1, 10)])
    pset = load_parameter_set()
    q0 = np.array(pset.q0, float)
    if "q_r0[4]" in cascade:
        q0[3] = cascade["q_r0[4]"]
    r0 = start_position(replace(pset, q0=q0))
    k0 = int(np.searchsorted(t, T_PUSH))
    after = slice(k0, None)
    dev = np.linalg.norm(r - r_ref, axis=1) * 1e3
    qd = np.column_stack([s.get(f"plant.qd[{i}]") for i in range(1, 8)])
    speed = np.linalg.norm(np.diff(r[k0:], axis=0), axis=1) / np.diff(t[k0:])
    err = np.linalg.norm(r - r0, axis=1) * 1e3
    outside = np.nonzero(dev[after] > tol_mm)[0]
    if len(outside) == 0:
        rec = 0.0
    elif outside[-1] + k0 >= len(t) - 1:
        rec = None
    else:
        rec = float(t[outside[-1] + k0 + 1] - T_PUSH)
    m = res.metrics
    return {"direction": direction, "impulse_ns": impulse, "stop_time_s": stop_time,
            "tool_excursion_mm": round(float(dev[after].max()), 3),
            "deviation_before_push_mm": round(float(dev[:k0].max()), 6),
            "recovery_time_s": None if rec is None else round(rec, 3), "tol_mm": tol_mm,
            "error_to_r0_at_push_mm": round(float(err[k0]), 2),
            "max_error_to_r0_after_push_mm": round(float(err[after].max()), 2),
            "final_error_to_r0_mm": round(float(err[-1]), 2),
            "tool_peak_speed_m_s": round(float(speed.max()), 4),
            "qd_peak_over_limit": [round(float(x), 3) for x in np.abs(qd[after]).max(axis=0) / pset.qd_limit],
            "pendulum_max_deg": round(float(np.degrees(np.abs(q[after, 7:9]).max())), 3),
            "min_elbow_deg": round(float(np.degrees(np.abs(q[after, 3]).min())), 2),
            "within_limits": m.get("within_limits"), "balanced": m.get("balanced"),
            "limit_violations": m.get("limit_violations")}


def main(argv=None) -> int:
    from cosim.score import shipped_variants

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", default="sr-inverse", help="a shipped score variant")
    ap.add_argument("--candidate", help="instead: q_angle,q_rate,q_position,q_velocity,q_integral,r "
                    "over --base (benchmarks.push_lqr_scan)")
    ap.add_argument("--base", default="sr-inverse")
    ap.add_argument("--inner", type=float, default=None)
    ap.add_argument("--direction", default="+x", choices=["+x", "-x", "+y", "-y"])
    ap.add_argument("--impulse", type=float, default=0.006)
    ap.add_argument("--stop-time", type=float, default=20.0)
    ap.add_argument("--tol-mm", type=float, default=5.0)
    a = ap.parse_args(argv)
    if not a.impulse > 0:
        ap.error(f"--impulse must be > 0 N s, got {a.impulse}")
    if not a.stop_time > T_PUSH + DURATION:
        ap.error(f"--stop-time must be > {T_PUSH + DURATION} s (the push ends there), got {a.stop_time}")
    if not a.tol_mm > 0:
        ap.error(f"--tol-mm must be > 0, got {a.tol_mm}")
    if a.inner is not None and not a.inner > 0:
        ap.error(f"--inner must be > 0 rad/s, got {a.inner}")
    shipped = {x.name: x for x in shipped_variants()}
    if not a.candidate and a.variant not in shipped:
        ap.error(f"--variant {a.variant!r}: not a shipped score variant; expected one of {', '.join(shipped)}")
    if a.candidate:
        from .push_lqr_scan import design, parameters

        from .push_lqr_scan import parse_candidate

        try:
            params = parameters(design(parse_candidate(a.candidate))[0], a.base, a.inner)
        except (ValueError, KeyError) as e:
            ap.error(f"--candidate {a.candidate} --base {a.base}: {e}")
        name = f"{a.base} + {a.candidate}"
    else:
        params, name = shipped[a.variant].parameters, a.variant
    cascade = {k.split(".", 1)[1]: x for k, x in params.items() if k.startswith("cascade.")}
    out = {"variant": name, **response(cascade, a.direction, a.impulse, a.stop_time, a.tol_mm)}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
