"""A faster swing-up (issue 24 item 3): the free-final-time swing-up OCP, shipped as a
trajectory artifact for a TVLQR variant (``SwingUpLQRFast``).

The thesis's trajectory takes its fixed t1 = 2 s and uses at most 37 % of a joint velocity
limit and 27 % of a torque limit (Table 3.3). Within the full limits of Table A.1 the
swing-up takes about 0.2 s (:class:`~.physical_limit.MinTimeSwingUp`), every limit
saturated: no reserve for the feedback. The shipped fast trajectory is the time-optimal
swing-up within ``FAST_LIMIT_SCALE`` = 40 % of the Table A.1 velocity and torque limits of
joints 1..7 (about the thesis trajectory's own peak usage, leaving 60 % to the TVLQR's
feedback and to model error; the angle limits stay at 100 %, the start posture (3.22) uses
75 % of joint 2's range):

1. min t1 on 40 then 80 nodes (warm-started, the first from the thesis trajectory scaled in
   time): t1* (free final time);
2. t1_ship = t1* (80 nodes) times ``MARGIN`` rounded up to 10 ms, so that the 1 ms grid (the
   TVLQR's table) is feasible too;
3. the least-effort swing-up at the fixed t1_ship on a 5 ms grid (``FINE_STEP``) within the
   same 40 % limits, warm-started from step 1, then interpolated onto the 1 ms grid of the
   TVLQR's table (q by cubic Hermite from q and qd, qd, qdd and tau linearly). The dynamics
   residual of the interpolated 1 ms trajectory is recorded in the artifact's ``problem``
   (``residual_1ms_max_nm``); the TVLQR's feedback absorbs it. A collocation solve directly on
   the 1 ms grid (about 500 nodes) did not finish on the shared machine before the deadline.

The artifact (same format as the thesis's, :func:`~.trajectory.save_trajectory`) is
``pyfmu_controllers/data/swingup_fast_trajectory.npz``; its ``param_hash`` is the parameter
set's hash. Regenerate it with ``cosim limit --fast-trajectory``.

**The smooth variant** (``SwingUpLQRSmooth``, ``swingup_smooth_trajectory.npz``, ``cosim limit
--fast-trajectory --smooth``): the same problem and method with joint acceleration bounds
|qdd_i| <= a_i on joints 1..7 at every node (:func:`smooth_accel_limit`) and |qdd_8|, |qdd_9|
<= ``SMOOTH_PENDULUM_ACCEL`` (the D-T1 filter measures the pendulum's velocities too). The fast trajectory
drives axis 7 to its velocity bound within about 5 ms (|qdd7| up to 473 rad/s^2); behind the
D-T1 velocity filter (6.2), whose steady velocity error on a constant acceleration a is T1 a,
the TVLQR sees that velocity late and overshoots the Table A.1 limit (docs/physical-limit.md,
"Under sensors"). The bound a_i = ``SMOOTH_LAG_FRACTION`` qd_max_i / T1 keeps that error
within a stated fraction of the velocity limit, inside the 60 % reserve the 40 % scale leaves.
Measured (docs/physical-limit.md, "The smooth fast swing-up"): it lowers axis 7's early
overshoot but does not make the swing-up survive the sensors; the velocity limits of axes 6
and 7 still break in every run of the robustness sweep: the lag acts in the closed loop
(the TVLQR's feedback on the filtered velocities), not only through the trajectory's own
acceleration.
"""

from __future__ import annotations

import math
import time

import numpy as np

from sip_physics.parameters import ParameterSet, load_parameter_set

from .ik_guess import JointTrajectory
from .physical_limit import MinTimeSwingUp
from .trajectory import DATA_DIR, Trajectory, load_trajectory, save_trajectory
from .weights import DT1_TIME_CONSTANT, TS

FAST_PATH = DATA_DIR / "swingup_fast_trajectory.npz"
SMOOTH_PATH = DATA_DIR / "swingup_smooth_trajectory.npz"
#: the D-T1 lag's steady velocity error T1 * a_i allowed, as a fraction of the Table A.1
#: velocity limit of the joint (assumed: a third of the 60 % reserve of the 40 % scale)
SMOOTH_LAG_FRACTION = 0.2
#: |qdd_8|, |qdd_9| bound of the pendulum (rad/s^2): the thesis trajectory's own peak |qdd_8|
#: (76.8 rad/s^2), which its TVLQR survives under the sensors (the D-T1 filter measures the
#: pendulum's velocities too)
SMOOTH_PENDULUM_ACCEL = 77.0
FAST_LIMIT_SCALE = 0.4
MARGIN = 1.05
NODES = (40, 80)
FINE_STEP = 0.005  # s, grid of the fixed-t1 solve
PROBLEM_VERSION = 1


def problem_definition(variant: str = "fast", accel_limit=None, qd_scale=None, **extra) -> dict:
    """The artifact's ``problem`` dict; the fast variant's is the one committed with it."""
    d = {"problem_version": PROBLEM_VERSION, "variant": variant, "limit_scale": FAST_LIMIT_SCALE,
         "margin": MARGIN, "min_time_nodes": list(NODES),
         "formulation": "min t1 (free final time) on the min-time nodes, then least effort "
                        "sum (tau/tau_max)^2 at t1_ship = ceil(margin t1*, 10 ms) on the 1 ms grid; "
                        "trapezoidal collocation, inverse dynamics at every node, "
                        "limits scaled by limit_scale"}
    if accel_limit is not None:
        d["accel_limit_rad_s2"] = [float(a) for a in accel_limit]
        d["formulation"] += "; |qdd_i| <= accel_limit_rad_s2[i] on joints 1..7 at every node"
    if qd_scale is not None:
        d["qd_scale"] = [float(a) for a in qd_scale]
        d["formulation"] += "; |qd_i| <= limit_scale qd_scale[i] qd_max_i"
    d.update(extra)
    return d


def smooth_accel_limit(pset: ParameterSet | None = None, fraction: float = SMOOTH_LAG_FRACTION,
                       T1: float = DT1_TIME_CONSTANT) -> np.ndarray:
    """a_i = fraction qd_max_i / T1 (rad/s^2, joints 1..7): the D-T1 filter's steady velocity
    error T1 a on a constant acceleration a (the ramp response of s / (T1 s + 1)) at most
    ``fraction`` of the Table A.1 velocity limit (T1 = 15 ms, 5.2)."""
    pset = pset or load_parameter_set()
    if not 0 < fraction <= 1 or T1 <= 0:
        raise ValueError(f"smooth_accel_limit: fraction must be in (0, 1], T1 > 0 s; got {fraction}, {T1}")
    return fraction * np.asarray(pset.qd_limit, float) / T1


def smooth_problem(pset: ParameterSet | None = None, fraction: float = SMOOTH_LAG_FRACTION,
                   pendulum_accel: float | None = None) -> dict:
    """Keyword arguments of :func:`compute_fast_trajectory` for the smooth variant
    (``pendulum_accel``: also |qdd_8|, |qdd_9| <= that, rad/s^2)."""
    a = smooth_accel_limit(pset, fraction)
    extra = {"lag_fraction": fraction, "dt1_time_constant_s": DT1_TIME_CONSTANT,
             "accel_limit_rule": "a_i = lag_fraction qd_max_i / dt1_time_constant_s (joints 1..7)"}
    if pendulum_accel is not None:
        if not pendulum_accel > 0:
            raise ValueError(f"smooth_problem: pendulum_accel must be > 0 rad/s^2, got {pendulum_accel}")
        a = np.r_[a, pendulum_accel, pendulum_accel]
        extra["pendulum_accel_rad_s2"] = float(pendulum_accel)
    return {"variant": "smooth", "accel_limit": a, "extra": extra}


def compute_fast_trajectory(pset: ParameterSet | None = None, limit_scale: float = FAST_LIMIT_SCALE,
                            nodes=NODES, margin: float = MARGIN, progress=None, variant: str = "fast",
                            accel_limit=None, qd_scale=None, extra: dict | None = None) -> Trajectory:
    """The free-final-time swing-up within ``limit_scale`` of Table A.1 (module docstring);
    ``accel_limit``/``qd_scale``: the optional bounds of :class:`MinTimeSwingUp`."""
    pset = pset or load_parameter_set()
    say = progress or (lambda _m: None)
    guess_traj = load_trajectory().joint_trajectory()
    stages = []
    res = None
    bounds = {"accel_limit": accel_limit, "qd_scale": qd_scale}
    for n in nodes:
        p = MinTimeSwingUp(pset, n=n, limit_scale=limit_scale, **bounds)
        res = p.solve(p.guess(guess_traj))
        guess_traj = JointTrajectory(t=res.t, q=res.q, qd=res.qd, qdd=res.qdd, tau=res.tau)
        stages.append({**res.stats, "t1": res.t1})  # stage "min-time N=.."
        say(f"fast swing-up: min t1 on {n} nodes within {limit_scale:.0%} of Table A.1: {res.t1:.4f} s")
    t1 = math.ceil(res.t1 * margin * 100 - 1e-9) / 100
    n = int(round(t1 / FINE_STEP)) + 1
    p = MinTimeSwingUp(pset, n=n, limit_scale=limit_scale, **bounds)
    t0 = time.perf_counter()
    fine = p.feasible(t1, p.guess(guess_traj, t1))
    stages.append({**fine.stats, "t1": t1})  # stage "swing-up t1=.."
    say(f"fast swing-up: t1 = {t1:.2f} s on {n} nodes ({time.perf_counter() - t0:.0f} s)")
    t = np.arange(int(round(t1 / TS)) + 1) * TS
    t[-1] = t1
    q = _hermite(fine.t, fine.q, fine.qd, t)
    lin = lambda v: np.vstack([np.interp(t, fine.t, row) for row in v])  # noqa: E731
    qd, qdd, tau = lin(fine.qd), lin(fine.qdd), lin(fine.tau)
    resid = _residual_max(p.model, q, qd, qdd, tau)
    problem = problem_definition(variant, accel_limit, qd_scale, **(extra or {}))
    problem.update({"t1": t1, "nodes": int(t.size), "t1_min_s": res.t1, "collocation_nodes": n,
                    "residual_1ms_max_nm": resid})
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, tau=tau, param_hash=pset.hash(), problem=problem, stages=stages)


def _hermite(tk, q, qd, t):
    """Cubic Hermite interpolation of each row of q (with derivative qd) at t."""
    from scipy.interpolate import CubicHermiteSpline

    return np.vstack([CubicHermiteSpline(tk, q[i], qd[i])(t) for i in range(q.shape[0])])


def _residual_max(model, q, qd, qdd, tau) -> float:
    """max |inverse dynamics - [tau; 0; 0]| over the nodes (N m)."""
    r = model.residual.map(q.shape[1])(q, qd, qdd, tau, np.zeros((2, q.shape[1])))
    return float(np.abs(np.array(r)).max())


def load_fast_trajectory(pset: ParameterSet | None = None, path=None, _cmd="--fast-trajectory") -> Trajectory:
    """The committed fast artifact; a ValueError if it was made for another parameter set."""
    tr = load_trajectory(path or FAST_PATH)
    pset = pset or load_parameter_set()
    if tr.param_hash != pset.hash():
        raise ValueError(f"{path or FAST_PATH}: made for parameter set {tr.param_hash[:16]}, the current one is "
                         f"{pset.hash()[:16]}; regenerate it with `cosim limit {_cmd}`")
    return tr


def load_smooth_trajectory(pset: ParameterSet | None = None, path=None) -> Trajectory:
    """The committed smooth artifact (``SwingUpLQRSmooth``); a ValueError for another parameter set."""
    return load_fast_trajectory(pset, path or SMOOTH_PATH, "--fast-trajectory --smooth")


def held_at_rest(tr: Trajectory, pset: ParameterSet | None = None) -> Trajectory:
    """``tr`` with its last torque row replaced by the static torque g_r(q(t1)) of (2.37).

    The TVLQR holds the table's last row after t1 (4.3: until the switch). The time-optimal
    trajectory reaches rest at t1 still braking (qdd(t1) up to 470 rad/s^2 on the wrist axes),
    so its last torque is the braking torque, up to 51 N m from the static one on axis 1, and
    held it drives the arm off (docs/physical-limit.md, "Why 0 % under sensors"). Under the
    zero-order hold of the 1 ms grid the last row acts only from t1 on, where the trajectory
    is at rest: the torque that keeps it there is g_r(q(t1)) (qd = qdd = 0, pendulum upright,
    whose own gravity torque is 0). The thesis's trajectory ends with its torque within 0.034 N m
    of it, so only the fast variant needs this."""
    import casadi as ca

    from sip_physics import system

    pset = pset or load_parameter_set()
    q = ca.SX.sym("q", 9)
    g = ca.Function("g", [q], [system.gravity_vector(q, pset.params)])
    tau = np.array(tr.tau, float, copy=True)
    tau[:, -1] = np.asarray(g(np.asarray(tr.x)[:9, -1])).ravel()[:tau.shape[0]]
    from dataclasses import replace

    return replace(tr, tau=tau)


def write_fast_trajectory(pset: ParameterSet | None = None, path=FAST_PATH, progress=None,
                          smooth: bool = False, lag_fraction: float = SMOOTH_LAG_FRACTION,
                          pendulum_accel: float | None = SMOOTH_PENDULUM_ACCEL) -> Trajectory:
    kw = smooth_problem(pset, lag_fraction, pendulum_accel) if smooth else {}
    tr = compute_fast_trajectory(pset, progress=progress, **kw)
    save_trajectory(tr, path)
    return tr


def peak_ratios(tr: Trajectory, pset: ParameterSet | None = None) -> dict:
    """max |value| / Table A.1 limit per joint 1..7 for q, qd, tau."""
    pset = pset or load_parameter_set()
    return {k: [float(x) for x in v] for k, v in tr.limit_ratios(pset).items()}


def peak_torques(tr: Trajectory) -> list[float]:
    return [float(x) for x in np.abs(tr.tau).max(axis=1)]
