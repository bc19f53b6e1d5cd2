"""``cosim limit``: the physical limit of the closed loop (issue 18 item 3, docs/physical-limit.md).

Writes ``cosim/score/physical_limit.json`` (``--out``): the largest recoverable 50 ms push
per direction within Table A.1 (with and without the tool-travel bound), the reduced-model
check against its closed form, the shortest swing-up time and the shipped trajectory's.
``--fast-trajectory`` instead (re)computes the fast swing-up artifact
(``pyfmu_controllers/data/swingup_fast_trajectory.npz``, see :mod:`.fast_swingup`);
with ``--smooth`` its variant with joint acceleration bounds (``swingup_smooth_trajectory.npz``,
``--lag-fraction``, ``--pendulum-accel``).
``--json`` prints the result as one JSON object. Exit 1 when IPOPT fails (its status on
stderr), 2 for usage errors.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .ocp_common import SolverFailure

DEFAULT_OUT = Path("cosim") / "score" / "physical_limit.json"


def run_limit(args) -> int:
    from . import physical_limit as pl

    say = (lambda _m: None) if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    if args.horizon <= 0 or args.nodes < 10 or args.workers < 1:
        print("cosim limit: --horizon must be > 0 s, --nodes >= 10, --workers >= 1", file=sys.stderr)
        return 2
    smooth = getattr(args, "smooth", False)
    frac, pa = getattr(args, "lag_fraction", None), getattr(args, "pendulum_accel", None)
    if (smooth or frac is not None or pa is not None) and not args.fast_trajectory:
        print("cosim limit: --smooth, --lag-fraction and --pendulum-accel need --fast-trajectory", file=sys.stderr)
        return 2
    if (frac is not None or pa is not None) and not smooth:
        print("cosim limit: --lag-fraction and --pendulum-accel need --smooth", file=sys.stderr)
        return 2
    if frac is not None and not 0 < frac <= 1:
        print(f"cosim limit: --lag-fraction must be in (0, 1], got {frac}", file=sys.stderr)
        return 2
    if pa is not None and not pa >= 0:
        print(f"cosim limit: --pendulum-accel must be >= 0 rad/s^2 (0: unbounded), got {pa}", file=sys.stderr)
        return 2
    try:
        if args.fast_trajectory:
            from . import fast_swingup as fs

            out = Path(args.out) if args.out else (fs.SMOOTH_PATH if smooth else fs.FAST_PATH)
            kw = {"smooth": True, "lag_fraction": fs.SMOOTH_LAG_FRACTION if frac is None else frac,
                  "pendulum_accel": fs.SMOOTH_PENDULUM_ACCEL if pa is None else (pa if pa > 0 else None)
                  } if smooth else {}
            tr = fs.write_fast_trajectory(path=out, progress=say, **kw)
            data = {"path": str(out), "t1_s": float(tr.t[-1]), "t1_min_s": tr.problem["t1_min_s"],
                    "peak_torque_nm": fs.peak_torques(tr), "limit_ratios": fs.peak_ratios(tr),
                    "peak_qdd_rad_s2": [float(x) for x in abs(tr.qdd).max(axis=1)]}
        else:
            out = Path(args.out) if args.out else DEFAULT_OUT
            cmd = "cosim limit" + (f" --out {args.out}" if args.out else "")
            if args.workers != 1:
                cmd += f" --workers {args.workers}"
            if args.horizon != 1.0 or args.nodes != 30:
                cmd += f" --horizon {args.horizon:g} --nodes {args.nodes}"
            data = pl.compute_physical_limit(horizon_s=args.horizon, n_rec=args.nodes, progress=say, command=cmd,
                                            workers=args.workers)
            pl.write_json(data, out)
            say(f"wrote {out}")
    except SolverFailure as e:
        print(f"cosim limit: {e}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(data, sort_keys=True))
    return 0
