"""The shipped thesis scenarios end to end on the real FMUs, against the thesis's figures.

The FMUs are built once per session into ``build/fmus`` (as ``cosim build``), or taken from
the folder named by ``COSIM_TEST_FMU_DIR``. Our robot links 1-6 differ from the thesis's (DESIGN.md
section 6), so full-system figures are asserted as "close", with the tolerance stated.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from cosim.results import run_scenario

ENV_DIR = os.environ.get("COSIM_TEST_FMU_DIR")


@pytest.fixture(scope="module")
def fmu_dir(request) -> Path:
    return Path(ENV_DIR) if ENV_DIR else request.getfixturevalue("project_fmus")


@pytest.fixture
def metrics_of(fmu_dir, tmp_path):
    def run(name: str) -> dict:
        return run_scenario(name, out_dir=tmp_path / name, quiet=True, fmu_dir=fmu_dir, plots=False).metrics
    return run


def test_open_loop_exceeds_the_limits_within_half_a_second(metrics_of):
    m = metrics_of("thesis-open-loop")          # 5.1, Fig 5.1
    assert m["first_limit_violation_s"] is not None and m["first_limit_violation_s"] < 0.5
    assert m["swingup_max_feedback_torque_nm"] == 0.0     # u = u_d: no feedback
    assert m["swingup_success"] is False


def test_swingup_with_ideal_sensors(metrics_of):
    m = metrics_of("thesis-swingup")            # 5.1, Figs 5.2-5.3
    assert m["swingup_success"] is True and m["switch_time_s"] is not None
    assert m["swingup_max_feedback_torque_nm"] < 0.2      # thesis: below 0.2 Nm
    # thesis: below 0.03 deg; with our links 1-6 up to about 0.09 deg (axis 7)
    assert max(m["swingup_max_joint_error_deg"]) < 0.15
    assert m["limit_violations"] == []


def test_stabilization_with_disturbance_pulses(metrics_of):
    m = metrics_of("thesis-stabilization")      # 5.2, Figs 5.6-5.7
    assert m["swingup_success"] is True
    q8, q9 = m["max_pendulum_deflection_deg"]
    assert q8 == pytest.approx(3.1, abs=0.5) and q9 < q8  # thesis: 3.1 deg, axis 8
    robot = m["max_robot_deflection_deg"]
    assert robot.index(max(robot)) == 3                   # thesis: axis 4 ...
    assert max(robot) == pytest.approx(35.0, abs=5.0)     # ... 35 deg
    # thesis: below 0.085 mm; ours 0.060 mm after the fade, 0.089 mm with it (the fade mixes
    # both controllers, 4.31; the thesis figure does not say whether it is included)
    assert m["cartesian_max_position_error_after_fade_mm"] < 0.085
    assert m["cartesian_max_velocity_error_mm_s"] < 0.71  # thesis: below 0.71 mm/s
    assert m["limit_violations"] == []


def test_calibration_offsets_forced_switch(metrics_of):
    m = metrics_of("thesis-calibration-offsets")  # 5.2, Fig 5.8
    assert m["switch_time_s"] == pytest.approx(2.5, abs=1.5e-3)
    assert m["swingup_success"] is True
    # the integrators bring the (measured) tool back to r0 despite the offsets and pulses
    assert m["final_tool_position_error_mm"] < 0.3


def test_swingup_with_quantization_and_velocity_filter(metrics_of):
    m = metrics_of("thesis-swingup-sensors")      # 5.1, Figs 5.4-5.5
    assert m["swingup_success"] is True
    e8, e9 = m["swingup_max_joint_error_deg"][7:]
    assert e8 == pytest.approx(1.9, abs=0.5) and e9 == pytest.approx(1.2, abs=0.5)  # thesis 1.9, 1.2
    assert m["switch_time_s"] == pytest.approx(4.6, abs=0.3)  # thesis: about 4.6 s
    assert m["swingup_max_feedback_torque_nm"] < 3.5   # thesis: below 3 Nm (our links differ)
    assert m["limit_violations"] == []


def test_experiment_gains_on_the_elastic_plant(metrics_of):
    """6.2-6.3 settings on the elastic plant with its joint torque loop (4.27): stable to the
    end through both pulses, no limit violation (no friction: no limit cycle expected)."""
    m = metrics_of("thesis-experiment-gains")
    assert m["swingup_success"] is True
    assert m["limit_violations"] == []
    assert max(m["max_pendulum_deflection_deg"]) < 10.0


def test_bearing_friction_gives_the_limit_cycle_of_6_3(fmu_dir, tmp_path):
    """With the (fitted) Coulomb friction of axes 8 and 9 the stabilized pendulum settles into a
    limit cycle; half peak-to-peak between the switch transient and the first pulse (5-12 s):
    q8 3.6 deg and q9 0.32 deg in the experiment (6.3). Without friction there is none."""
    import numpy as np

    def amplitudes(name):
        r = run_scenario(name, out_dir=tmp_path / name, quiet=True, fmu_dir=fmu_dir, plots=False,
                         stop_time=12.0)
        s = r.series
        window = (s.time >= 5.0) & (s.time < 12.0)
        q = s.values[window][:, [s.names.index("plant.q[8]"), s.names.index("plant.q[9]")]]
        # and the metric the results table reports (half peak-to-peak over the last 2 s)
        return np.degrees(np.ptp(q, axis=0) / 2), r.metrics["limit_cycle_amplitude_deg"]

    (a8, a9), (m8, m9) = amplitudes("thesis-experiment-friction")
    assert a8 == pytest.approx(3.6, abs=0.3) and a9 == pytest.approx(0.32, abs=0.1)
    assert m8 == pytest.approx(3.6, abs=0.3) and m9 == pytest.approx(0.32, abs=0.1)
    (b8, b9), _ = amplitudes("thesis-experiment-gains")
    assert b8 < 0.1 and b9 < 0.1  # no friction: quiet within a few encoder steps
