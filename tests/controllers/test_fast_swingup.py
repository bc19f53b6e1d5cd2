"""The fast swing-up variant (issue 24 item 3): the committed free-final-time trajectory and
the SwingUpLQRFast closed loop of cosim/scenarios/fast-swingup.toml."""

from __future__ import annotations

import numpy as np
import pytest

from pyfmu_controllers import fast_swingup as fs
from pyfmu_controllers.ocp_full import boundary_states
from pyfmu_controllers.trajectory import load_trajectory


@pytest.fixture(scope="module")
def fast(pset):
    return fs.load_fast_trajectory(pset)


def test_fast_trajectory_is_the_free_final_time_swingup(pset, fast):
    """Made for the default parameter set; starts hanging (3.26a), ends upright at rest
    (3.26b) on the 1 ms grid; its t1 is the min-time t1* times the 5 % margin rounded up to
    10 ms; the min time converged in the grid (40 vs 80 nodes within 0.5 %); within 40 % of
    the Table A.1 velocity and torque limits and at them (time-optimal: a limit is active)."""
    xs, xe = boundary_states(pset)
    assert np.allclose(fast.x[:, 0], xs, atol=1e-9) and np.allclose(fast.x[:, -1], xe, atol=1e-9)
    assert np.allclose(np.diff(fast.t), 1e-3, atol=1e-12)
    t1_min = fast.problem["t1_min_s"]
    assert t1_min * 1.05 <= fast.t[-1] <= t1_min * 1.05 + 0.01 + 1e-9
    mins = [s["t1"] for s in fast.stages if s["stage"].startswith("min-time")]
    assert len(mins) == 2 and mins[1] == pytest.approx(mins[0], rel=5e-3)
    r = fs.peak_ratios(fast, pset)
    assert max(r["qd"]) <= 0.4 + 1e-3 and max(r["tau"]) <= 0.4 + 1e-3
    assert max(max(r["qd"]), max(r["tau"])) == pytest.approx(0.4, abs=1e-3)
    assert max(r["q"]) <= 1.0


def test_fast_trajectory_against_the_fixed_time_one(pset, fast):
    """At most a third of the thesis trajectory's fixed t1 = 2 s."""
    thesis = load_trajectory()
    assert thesis.t[-1] == 2.0
    assert fast.t[-1] <= thesis.t[-1] / 3


def test_fast_scenario_swings_up_and_switches(project_fmus, tmp_path, fast, pset):
    """cosim/scenarios/fast-swingup.toml on the real FMUs: the TVLQR brings the pendulum to
    within 0.15 deg of upright at t1 = 0.49 s (0.123 deg; 0.039 deg before held_at_rest, whose
    stationary terminal cost at the held equilibrium changes every gain of the table a little), the supervisor switches at the r_y crossing
    within 0.25 s of t1 (0.703 s), no Table A.1 limit is violated, the peak torques stay
    within 40 % of Table A.1 (+1 %), and the cascade holds the pendulum within 0.5 deg over
    the last second. With the held last row at rest (held_at_rest) the hand-over keeps the
    pendulum within 2 deg (0.10 deg measured), so the thesis's swingup_success is True (with
    the trajectory's braking torque held it was a 6.4 deg transient)."""
    from cosim.results import run_scenario

    res = run_scenario("fast-swingup", out_dir=tmp_path / "fast", quiet=True, fmu_dir=project_fmus, plots=False)
    m = res.metrics
    t1 = float(fast.t[-1])
    assert m["limit_violations"] == []
    assert t1 <= m["switch_time_s"] <= t1 + 0.25
    assert max(m["max_pendulum_deflection_deg"]) < 2.0
    assert m["swingup_success"] is True
    data = np.genfromtxt(tmp_path / "fast" / "timeseries.csv", delimiter=",", names=True)
    t = data["time_s"]
    q = np.degrees(np.vstack([data["plantq8_rad"], data["plantq9_rad"]]))
    tau = np.vstack([data[f"planttau{i}_Nm"] for i in range(1, 8)])
    k1 = int(np.argmin(np.abs(t - t1)))
    assert np.abs(q[:, k1]).max() < 0.15
    assert np.abs(q[:, t >= t[-1] - 1.0]).max() < 0.5
    assert np.all(np.abs(tau).max(axis=1) <= 0.41 * pset.tau_limit)


def test_held_row_is_the_static_torque(pset, fast):
    """SwingUpLQRFast's held last row (held_at_rest) is at rest: its torque is the gravity
    torque g_r(q(t1)) of (2.37), computed here independently (RNEA with qd = qdd = 0), equal to
    the thesis trajectory's end torque (same end posture (3.22)) within 0.034 N m; the
    committed trajectory's own end torque is the braking torque, tens of N m away."""
    import casadi as ca

    from sip_physics import system

    held = fs.held_at_rest(fast, pset)
    q = ca.SX.sym("q", 9)
    rnea = ca.Function("id", [q], [system.inverse_dynamics(q, ca.SX.zeros(9), ca.SX.zeros(9), None,
                                                           pset.params)])
    g = np.asarray(rnea(fast.x[:9, -1])).ravel()
    assert np.allclose(held.tau[:, -1], g[:7], atol=1e-9) and np.allclose(g[7:], 0.0, atol=1e-6)
    assert np.array_equal(held.tau[:, :-1], fast.tau[:, :-1])
    assert np.abs(held.tau[:, -1] - load_trajectory().tau[:, -1]).max() < 0.05
    assert np.abs(fast.tau[:, -1] - g[:7]).max() > 20.0


@pytest.mark.slow
def test_held_row_keeps_the_pendulum_up(project_fmus, tmp_path):
    """With ideal sensors and the switch withheld (q_switch_max = 1e-9) the stationary TVLQR
    holds the fast swing-up's end for 3 s: no divergence, no Table A.1 limit, the pendulum
    within 0.01 deg over the last second (with the braking torque held it diverged at 1.63 s)."""
    from cosim.results import run_scenario

    f = tmp_path / "hold.toml"
    f.write_text('extends = "fast-swingup"\nname = "fast-hold"\nstop_time = 3.0\n'
                 '[fmus.supervisor]\nparameters = { q_switch_max = 1e-9 }\n')
    m = run_scenario(f, tmp_path / "hold", quiet=True, fmu_dir=project_fmus, plots=False).metrics
    assert m["handed_over"] is False and m["diverged"] is False
    assert m["limit_violations"] == [] and m["final_pendulum_deflection_deg"] < 0.01


# ------------------------------------------------------------------ the smooth variant


@pytest.fixture(scope="module")
def smooth(pset):
    return fs.load_smooth_trajectory(pset)


def test_smooth_accel_limit_is_the_lag_fraction_of_table_a1():
    """a_i = fraction qd_max_i / T1, from Table A.1's velocity limits (112.5 deg/s, axis 5
    180 deg/s) and T1 = 15 ms (5.2) written out here: the D-T1 filter's steady velocity error
    T1 a on a ramp is then fraction x the limit (checked on the filter's exact step response)."""
    qd_max = np.radians([112.5, 112.5, 112.5, 112.5, 180.0, 112.5, 112.5])
    assert np.allclose(fs.smooth_accel_limit(), 0.2 * qd_max / 0.015, rtol=1e-12)
    assert np.allclose(fs.smooth_accel_limit(fraction=0.1), 0.1 * qd_max / 0.015, rtol=1e-12)
    assert fs.SMOOTH_LAG_FRACTION == 0.2
    # ramp qd = a t through s / (T1 s + 1) (velocity from position): the measured velocity is
    # a (t - T1 (1 - exp(-t / T1))); its lag behind a t tends to T1 a
    a, T1, t = fs.smooth_accel_limit()[0], 0.015, 0.2
    lag = a * t - a * (t - T1 * (1 - np.exp(-t / T1)))
    assert lag == pytest.approx(0.2 * qd_max[0], rel=1e-5)


@pytest.mark.parametrize("kw", [{"fraction": 0.0}, {"fraction": 1.5}, {"fraction": -0.1}, {"T1": 0.0}])
def test_smooth_accel_limit_refuses_bad_arguments(kw):
    with pytest.raises(ValueError, match="fraction must be in"):
        fs.smooth_accel_limit(**kw)


def test_smooth_problem_and_min_time_refuse_bad_bounds(pset):
    from pyfmu_controllers.physical_limit import MinTimeSwingUp

    with pytest.raises(ValueError, match="pendulum_accel must be > 0"):
        fs.smooth_problem(pset, 0.2, pendulum_accel=-1.0)
    with pytest.raises(ValueError, match="accel_limit must be 7"):
        MinTimeSwingUp(pset, n=10, accel_limit=np.ones(5))
    with pytest.raises(ValueError, match="accel_limit must be 7"):
        MinTimeSwingUp(pset, n=10, accel_limit=-np.ones(7))
    with pytest.raises(ValueError, match="qd_scale must be 7 factors"):
        MinTimeSwingUp(pset, n=10, qd_scale=np.full(7, 1.5))


@pytest.mark.parametrize("argv, message", [
    (["limit", "--smooth"], "need --fast-trajectory"),
    (["limit", "--fast-trajectory", "--lag-fraction", "0.1"], "need --smooth"),
    (["limit", "--fast-trajectory", "--smooth", "--lag-fraction", "0"], "--lag-fraction must be in (0, 1]"),
    (["limit", "--fast-trajectory", "--smooth", "--pendulum-accel", "-5"], "--pendulum-accel must be >= 0"),
])
def test_limit_cli_refuses_bad_smooth_flags(argv, message, capsys):
    from cosim.cli import main

    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_smooth_trajectory_respects_its_bounds(pset, smooth):
    """The committed smooth artifact: made for the default parameter set, hanging at rest
    (3.26a) to upright at rest (3.26b) on the 1 ms grid; its acceleration bounds are the ones
    smooth_accel_limit gives for its lag fraction (+ the pendulum's, when set), every node of
    the 1 ms table within them (linear interpolation of the 5 ms solution keeps them) and at
    least one active (the bound shapes the trajectory); within 40 % of the Table A.1 velocity
    and torque limits; t1 = t1* x 1.05 rounded up to 10 ms; dynamics residual < 0.1 N m."""
    xs, xe = boundary_states(pset)
    assert np.allclose(smooth.x[:, 0], xs, atol=1e-9) and np.allclose(smooth.x[:, -1], xe, atol=1e-9)
    assert np.allclose(np.diff(smooth.t), 1e-3, atol=1e-12)
    p = smooth.problem
    assert p["variant"] == "smooth" and p["dt1_time_constant_s"] == 0.015
    # the shipped artifact was made with the code's defaults (an artifact without the
    # pendulum bound, or with another lag fraction, is stale: regenerate it)
    assert p["lag_fraction"] == fs.SMOOTH_LAG_FRACTION
    assert p["pendulum_accel_rad_s2"] == fs.SMOOTH_PENDULUM_ACCEL
    a = fs.smooth_accel_limit(pset, p["lag_fraction"])
    a = np.r_[a, p["pendulum_accel_rad_s2"], p["pendulum_accel_rad_s2"]]
    assert np.allclose(p["accel_limit_rad_s2"], a, rtol=1e-12)
    peak = np.abs(smooth.qdd[:a.size]).max(axis=1)
    assert np.all(peak <= a * (1 + 1e-5))
    assert np.any(peak >= a * (1 - 1e-3))
    r = fs.peak_ratios(smooth, pset)
    assert max(r["qd"]) <= 0.4 + 1e-3 and max(r["tau"]) <= 0.4 + 1e-3 and max(r["q"]) <= 1.0
    t1_min = p["t1_min_s"]
    assert t1_min * 1.05 <= smooth.t[-1] <= t1_min * 1.05 + 0.01 + 1e-9
    assert p["residual_1ms_max_nm"] < 0.1


def test_smooth_pendulum_bound_is_the_thesis_trajectorys_own_peak():
    """SMOOTH_PENDULUM_ACCEL's stated source: the shipped thesis trajectory's peak |qdd_8|
    (76.8 rad/s^2), rounded up to a whole rad/s^2."""
    from pyfmu_controllers.trajectory import load_trajectory

    peak8 = float(np.abs(load_trajectory().qdd[7]).max())
    assert round(peak8, 1) == 76.8
    assert fs.SMOOTH_PENDULUM_ACCEL == np.ceil(peak8)


def test_smooth_is_gentler_than_the_fast_one(fast, smooth):
    """Against SwingUpLQRFast's trajectory: axis 7's peak acceleration at least 10 x lower
    (473 rad/s^2 there), t1* at most 10 % longer."""
    assert np.abs(smooth.qdd[6]).max() * 10 <= np.abs(fast.qdd[6]).max()
    assert smooth.problem["t1_min_s"] <= 1.1 * fast.problem["t1_min_s"]


def test_smooth_scenario_swings_up_and_switches(project_fmus, tmp_path, smooth):
    """cosim/scenarios/smooth-swingup.toml (ideal sensors) on the real FMUs: the switch comes
    within 0.4 s of t1, the pendulum within 2 deg after it (swingup_success) and balanced over
    the last second, no Table A.1 limit violated, the TVLQR's feedback torque below 1 N m."""
    from cosim.results import run_scenario

    m = run_scenario("smooth-swingup", out_dir=tmp_path / "smooth", quiet=True, fmu_dir=project_fmus,
                     plots=False).metrics
    t1 = float(smooth.t[-1])
    assert m["limit_violations"] == [] and m["diverged"] is False
    assert t1 <= m["switch_time_s"] <= t1 + 0.4
    assert m["swingup_success"] is True and m["balanced"] is True
    assert max(m["max_pendulum_deflection_deg"]) < 2.0
    assert m["swingup_max_feedback_torque_nm"] < 1.0


@pytest.mark.parametrize("T1, breaks", [(0.015, True), (0.001, False)])
def test_smooth_under_the_dt1_filter(project_fmus, tmp_path, T1, breaks):
    """docs/physical-limit.md, "The smooth fast swing-up": with the thesis's sensors (14-bit q8,
    q9, D-T1 filter T1 = 15 ms, 5.2) on the nominal plant the smooth swing-up still breaks the
    Table A.1 velocity limits of axes 7 (1.13 x, from 0.071 s) and 6 (1.75 x, in the held phase);
    the same run with T1 = 1 ms breaks none: the filter's lag in the closed loop, not the
    trajectory's acceleration, is what fails it."""
    from cosim.results import run_scenario

    f = tmp_path / "s.toml"
    f.write_text('extends = "thesis-swingup-sensors"\nname = "smooth-sensors"\nstop_time = 3.0\n'
                 f'[fmus.swingup]\nfile = "SwingUpLQRSmooth.fmu"\n[fmus.sensors]\nparameters = {{ T1 = {T1} }}\n')
    m = run_scenario(f, tmp_path / "out", quiet=True, fmu_dir=project_fmus, plots=False).metrics
    assert m["diverged"] is False and m["balanced"] is True
    v = {(x["axis"], x["kind"]): x["ratio"] for x in m["limit_violations"]}
    if breaks:
        assert set(v) == {(6, "velocity"), (7, "velocity")}
        assert v[(7, "velocity")] == pytest.approx(1.13, abs=0.02) and v[(6, "velocity")] == pytest.approx(1.75, abs=0.02)
    else:
        assert v == {} and max(m["swingup_max_joint_error_deg"]) < 1.0
