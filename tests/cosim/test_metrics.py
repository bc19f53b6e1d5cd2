"""Metrics on synthetic series whose values are known by construction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.limits import Limits
from cosim.metrics import COMPARE_ROWS, DEFINITIONS, KEYS, compute_metrics, format_table, wrap

DEG = math.pi / 180
H = 1e-3
T = np.round(np.arange(10001) * H, 9)
Q0 = np.array([math.pi / 6, -math.pi / 2, -math.pi / 2, math.pi / 3, 0, math.pi / 6, math.pi / 2])
R0 = np.array([0.5, 0.1, 0.8])


def bump(c, s=0.05):
    return np.exp(-(((T - c) / s) ** 2))


def refs(fmu, name, n):
    return [(fmu, f"{name}[{i}]") for i in range(1, n + 1)]


def config(**extra):
    c = {"q": refs("plant", "q", 9), "qd": refs("plant", "qd", 9), "tau": refs("plant", "tau", 7),
         "q_d": refs("su", "q_d", 9), "qd_d": refs("su", "qd_d", 9),
         "tau_d": refs("su", "tau_d", 7), "r": refs("plant", "r", 3),
         "rd": refs("plant", "rd", 3), "r_d": refs("cas", "r_d", 3),
         "rd_d": refs("cas", "rd_d", 3), "switch": [("sup", "enable")]}
    c.update(extra)
    return c


def series():
    s = {}
    su = T < 2.0
    q_d = np.zeros((T.size, 9))
    q_d[:, :7] = Q0 + 0.1 * np.sin(math.pi * T / 2)[:, None] * su[:, None]
    q_d[:, 7] = np.where(su, math.pi * (1 - T / 2), 0.0)
    q = q_d.copy()
    q[:, 4] += 0.021 * DEG * bump(1.0)          # swing-up errors: axis 5 and 7 (Fig 5.3)
    q[:, 6] -= 0.022 * DEG * bump(1.5)
    q[:, 7] += 3.1 * DEG * bump(5.2)            # pendulum after the switch (Fig 5.6)
    q[:, 8] -= 1.0 * DEG * bump(8.2)
    q[:, 3] += 70 * DEG * bump(7.0)             # axis 4: 60 + 70 = 130 deg > 120 deg
    qd_d = np.zeros((T.size, 9))
    qd = qd_d.copy()
    qd[:, 5] += 0.5 * DEG * bump(1.9)
    tau_d = np.tile(np.array([0.0, 20.0, 1.0, -8.0, 0.5, 0.0, 0.1]), (T.size, 1))
    tau = tau_d.copy()
    tau[:, 1] += 0.15 * bump(1.2)
    tau[:, 3] -= 0.18 * bump(2.5)
    tau[:, 5] += 45.0 * bump(6.0)               # axis 6: 45 Nm > 30 Nm
    r_d = np.tile(R0, (T.size, 1))
    r = r_d.copy()
    r[:, 0] += 0.08e-3 * bump(5.1)
    r[:, 2] += 1e-3 * bump(3.75, 0.01)          # inside the fade: not a Cartesian error
    r[:, 0] += 1e-5 * np.clip(T - 9.0, 0, 1)    # 0.01 mm off r0 at the end
    rd = np.zeros((T.size, 3))
    rd[:, 1] += 0.7e-3 * bump(8.1)
    for name, a in (("plant.q", q), ("plant.qd", qd), ("plant.tau", tau), ("su.q_d", q_d),
                    ("su.qd_d", qd_d), ("su.tau_d", tau_d), ("plant.r", r), ("plant.rd", rd),
                    ("cas.r_d", r_d), ("cas.rd_d", np.zeros((T.size, 3)))):
        for j in range(a.shape[1]):
            s[f"{name}[{j + 1}]"] = a[:, j]
    s["sup.enable"] = (T >= 3.7).astype(float)
    return s


def test_metrics_of_a_known_run():
    m = compute_metrics(series(), T, config(), Limits(), scenario="synthetic",
                        coupling="gauss-seidel", loop_seconds=2.5, init_seconds=0.5, steps=10000)
    assert m["scenario"] == "synthetic" and m["coupling"] == "gauss-seidel"
    assert m["switch_time_s"] == 3.7
    err = m["swingup_max_joint_error_deg"]
    assert len(err) == 9
    assert err[4] == pytest.approx(0.021, rel=1e-6) and err[6] == pytest.approx(0.022, rel=1e-6)
    assert max(err[:4] + [err[5]] + err[7:]) < 1e-9
    assert m["swingup_max_velocity_error_deg_s"][5] == pytest.approx(0.5, rel=1e-6)
    assert m["swingup_max_feedback_torque_nm"] == pytest.approx(0.18, rel=1e-6)
    assert m["swingup_max_feedback_torque_per_axis_nm"][1] == pytest.approx(0.15, rel=1e-6)
    assert m["max_pendulum_deflection_deg"] == pytest.approx([3.1, 1.0], rel=1e-6)
    robot = m["max_robot_deflection_deg"]
    assert robot[3] == pytest.approx(70.0, rel=1e-6) and max(robot[:3] + robot[4:]) < 1e-9
    # the 1 mm bump on z at 3.75 s lies within the fade (3.7 .. 3.8 s): it is the peak from
    # the switch on (what the plot shows); after the fade the 0.08 mm bump at 5.1 s is
    assert m["cartesian_max_position_error_mm"] == pytest.approx(1.0, rel=1e-6)
    assert m["cartesian_max_position_error_per_axis_mm"][2] == pytest.approx(1.0, rel=1e-6)
    assert m["cartesian_max_position_error_after_fade_mm"] == pytest.approx(0.08, rel=1e-6)
    assert m["cartesian_max_velocity_error_mm_s"] == pytest.approx(0.7, rel=1e-6)
    assert m["cartesian_max_velocity_error_after_fade_mm_s"] == pytest.approx(0.7, rel=1e-6)
    assert m["final_tool_position_error_mm"] == pytest.approx(0.01, rel=1e-6)
    # limits: torque axis 6 from 45 b > 30, angle axis 4 from 60 + 70 b > 120
    v = m["limit_violations"]
    assert [(x["axis"], x["kind"]) for x in v] == [(6, "torque"), (4, "angle")]
    assert v[0]["time_s"] == pytest.approx(6.0 - 0.031, abs=1e-9)
    assert v[0]["ratio"] == pytest.approx(1.5, rel=1e-4) and v[0]["max_time_s"] == 6.0
    assert v[1]["time_s"] == pytest.approx(7.0 - 0.019, abs=1e-9)
    assert v[1]["ratio"] == pytest.approx(130 / 120, rel=1e-4)
    assert m["first_limit_violation_s"] == v[0]["time_s"]
    assert m["sim_seconds"] == 10.0 and m["steps"] == 10000
    # one real-time factor: simulated time / wall time of the loop (not of the initialization)
    assert m["loop_seconds"] == 2.5 and m["init_seconds"] == 0.5
    assert m["real_time_factor"] == 4.0 and m["us_per_step"] == 250.0
    assert set(m["definitions"]) == set(KEYS)  # every metric says what it means
    # the pendulum leaves 2 deg after the switch (3.1 deg): not "kept" with the default
    assert m["swingup_success"] is False
    m2 = compute_metrics(series(), T, config(kept_tolerance_deg=10.0))
    assert m2["swingup_success"] is True


def test_velocity_error_from_finite_differences_without_rd():
    s = series()
    w, a = 2 * math.pi, 0.08e-3
    s["plant.r[1]"] = R0[0] + a * np.sin(w * T)
    cfg = config()
    del cfg["rd"]
    m = compute_metrics(s, T, cfg)
    assert m["cartesian_max_velocity_error_after_fade_mm_s"] == pytest.approx(a * w * 1e3, rel=1e-5)
    # from the switch on the 1 mm bump in z (inside the fade) dominates: its peak slope is
    # 1 mm * sqrt(2 / e) / 0.01 s (central differences at 1 ms: 0.7 % low)
    bump_slope = 1.0 * math.sqrt(2 / math.e) / 0.01
    assert m["cartesian_max_velocity_error_mm_s"] == pytest.approx(bump_slope, rel=1e-2)
    assert any("finite differences" in n for n in m["notes"])


def test_missing_signals_give_null_and_a_note():
    s = series()
    for i in range(1, 10):
        del s[f"su.q_d[{i}]"]
    del s["sup.enable"]
    m = compute_metrics(s, T, config())
    assert m["swingup_max_joint_error_deg"] is None
    assert m["switch_time_s"] is None and m["max_pendulum_deflection_deg"] is None
    assert m["cartesian_max_position_error_mm"] is None
    assert any("su.q_d[1]" in n and "not recorded" in n for n in m["notes"])
    assert any("sup.enable" in n for n in m["notes"])
    # the rest still works
    assert m["swingup_max_feedback_torque_nm"] is not None and m["limit_violations"]
    empty = compute_metrics({}, np.zeros(0), config())
    assert empty["notes"] == ["no samples recorded"] and empty["limit_violations"] == []
    bare = compute_metrics({"x": T}, T, {})
    assert bare["swingup_success"] is None and bare["sim_seconds"] == 10.0
    assert bare["first_limit_violation_s"] is None


def test_no_switch_uses_swingup_end():
    s = series()
    cfg = config()
    del cfg["switch"]
    cfg["swingup_end_s"] = 2.0
    m = compute_metrics(s, T, cfg)
    assert m["switch_time_s"] is None
    # at 2 s the pendulum is up (q8 = 0), but it leaves 2 deg at 5.2 s
    assert m["swingup_success"] is False
    assert m["swingup_max_joint_error_deg"][6] == pytest.approx(0.022, rel=1e-6)


def test_wrap():
    np.testing.assert_allclose(wrap(np.array([0.0, math.pi, -math.pi, 3 * math.pi / 2, 7.0])),
                               [0.0, math.pi, math.pi, -math.pi / 2, 7.0 - 2 * math.pi])


def test_format_table():
    a = compute_metrics(series(), T, config(), scenario="a", loop_seconds=1.0)
    b = compute_metrics(series(), T, config(kept_tolerance_deg=10.0), scenario="b")
    table = format_table([a, b])
    lines = table.splitlines()
    assert lines[0].split()[-2:] == ["a", "b"]
    row = next(ln for ln in lines if ln.startswith("swing-up max joint error"))
    assert row.count("0.022 (axis 7)") == 2
    row = next(ln for ln in lines if ln.startswith("swing-up success"))
    assert row.split()[-2:] == ["no", "yes"]
    row = next(ln for ln in lines if ln.startswith("max pendulum deflection"))
    assert row.count("3.1 / 1 (axes 8 / 9)") == 2
    row = next(ln for ln in lines if ln.startswith("real-time factor"))
    assert row.split()[-2:] == ["10", "-"]  # 10 s simulated in 1 s of loop
    # the legend states every row's definition, the same text as metrics.json
    legend = lines[lines.index('legend (also in metrics.json, "definitions"):') + 1:]
    assert len(legend) == len(COMPARE_ROWS)
    for (key, _), line in zip(COMPARE_ROWS, legend):
        assert line.endswith(DEFINITIONS[key]) and a["definitions"][key] == DEFINITIONS[key]
    assert "simulated time per wall time of the stepping loop" in table


def test_limit_cycle_amplitude_over_the_last_seconds():
    """q8 = 3.6 deg sin(2 pi t / 1.5 s) + offset, q9 = 0.32 deg cos(...) in the last 3 s
    (6.3): half the peak-to-peak over the last 2 s (default) is the amplitude; a pulse
    before the window is ignored."""
    s = series()
    w = 2 * math.pi / 1.5
    last = T >= 7.0
    s["plant.q[8]"] = np.where(last, 0.5 * DEG + 3.6 * DEG * np.sin(w * T), 0.0)
    s["plant.q[9]"] = np.where(last, 0.32 * DEG * np.cos(w * T), 10 * DEG * bump(5.0))
    m = compute_metrics(s, T, config())
    # 2 s hold a whole period: the sampled sine reaches its peaks to within 1 - cos(w h / 2)
    assert m["limit_cycle_amplitude_deg"] == pytest.approx([3.6, 0.32], rel=1e-5)
    assert m["limit_cycle_window_s"] == 2.0
    m = compute_metrics(s, T, config(limit_cycle_window_s=6.0))  # now q9's 10 deg pulse is in
    assert m["limit_cycle_amplitude_deg"][1] == pytest.approx((10 + 0.32) / 2, rel=1e-4)
    m = compute_metrics(s, T, config(limit_cycle_window_s=6.5))  # starts in the fade: none
    assert m["limit_cycle_amplitude_deg"] is None
    assert any("limit_cycle_amplitude_deg" in n for n in m["notes"])


def test_cartesian_errors_from_the_controllers_error_outputs_and_signal_reference():
    s = series()
    e = np.zeros((T.size, 3))
    e[:, 1] = 0.05e-3 * bump(6.5)
    ed = np.zeros((T.size, 3))
    ed[:, 2] = -0.3e-3 * bump(6.6)
    for j in range(3):
        s[f"cas.e_z[{j + 1}]"] = e[:, j]
        s[f"cas.e_zd[{j + 1}]"] = ed[:, j]
        s[f"ref.r0[{j + 1}]"] = np.full(T.size, R0[j] + (1e-3 if j == 2 else 0.0))
    cfg = config(e_r=refs("cas", "e_z", 3), e_rd=refs("cas", "e_zd", 3),
                 tool_reference=refs("ref", "r0", 3))
    m = compute_metrics(s, T, cfg)
    assert m["cartesian_max_position_error_mm"] == pytest.approx(0.05, rel=1e-6)
    assert m["cartesian_max_velocity_error_mm_s"] == pytest.approx(0.3, rel=1e-6)
    assert m["cartesian_max_velocity_error_per_axis_mm_s"][2] == pytest.approx(0.3, rel=1e-6)
    # r(T) = r0 + 0.01 mm in x; the reference is 1 mm above r0
    assert m["final_tool_position_error_mm"] == pytest.approx(math.hypot(0.01, 1.0), rel=1e-6)


def test_robot_errors_are_not_wrapped_but_pendulum_errors_are():
    s = series()
    s["plant.q[7]"] = s["su.q_d[7]"] - 200 * DEG                  # a robot joint 200 deg off
    s["plant.q[8]"] = np.where(T < 1.0, s["su.q_d[8]"] - 2 * math.pi + 0.5 * DEG,
                               s["plant.q[8]"])                   # one turn + 0.5 deg: 0.5 deg
    m = compute_metrics(s, T, config())
    assert m["swingup_max_joint_error_deg"][6] == pytest.approx(200.0, rel=1e-9)
    assert m["swingup_max_joint_error_deg"][7] == pytest.approx(0.5, rel=1e-6)
