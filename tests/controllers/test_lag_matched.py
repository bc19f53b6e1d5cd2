"""The lag-matched velocity reference of the smooth fast swing-up (issue 24 item 3,
SwingUpLQRSmoothLag; docs/physical-limit.md, "The lag-matched velocity reference"): the offline
D-T1 filter (6.2)-(6.3) against the Sensors FMU, the option off = the old tables bit for bit,
the FMU's reference velocity = the Sensors FMU's output on the nominal trajectory, and the
nominal closed loop with the thesis's sensors (5.1: 14-bit q8, q9, T1 = 15 ms)."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description

from fmu_build.fmu import data_file_bytes
from fmu_build.validate import LogCapture, get_typed, open_instance, set_typed
from fmu_catalog.controllers import LAG_HOLD_TIME_CONSTANTS, lag_matched_table, swingup_definition
from pyfmu_controllers import weights as W
from pyfmu_controllers.fast_swingup import held_at_rest, load_fast_trajectory, load_smooth_trajectory
from pyfmu_controllers.sensors import dt1_filter
from pyfmu_controllers.tvlqr_law import N_TABLE

# sha256 of resources/<name>.bin as built from main before the option existed (main's
# build/fmus, 2026-12-22): the option off must leave these tables bit for bit
OLD_TABLE_SHA256 = {
    "SwingUpLQRFast": "77b2899ed4d384d5424143ff37b3cb0fe28020843c99ed0e65853b4a93975c2d",
    "SwingUpLQRSmooth": "546652c092f16db1e44b80a6e837ee5e36c7fe6c0bf5962412811698d7ffe8b7",
}


class _Fmu:
    """An extracted Co-Simulation FMU stepped on the 1 ms grid (set inputs, get outputs, doStep:
    the master's Gauss-Seidel order, cosim/master.py)."""

    def __init__(self, path: Path, params: dict[str, float] | None = None):
        self.md = read_model_description(str(path))
        self.dir = Path(extract(str(path)))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log = LogCapture()
        self.fmu = open_instance(self.dir, self.md, "CS", self.log, "lag")
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        if params:
            set_typed(self.fmu, [self.vars[n] for n in params], list(params.values()))
        self.fmu.exitInitializationMode()

    def run(self, inputs: dict[str, np.ndarray], outputs: list[str], N: int) -> np.ndarray:
        ins = [self.vars[n] for n in inputs]
        outs = [self.vars[n] for n in outputs]
        cols = np.column_stack([np.asarray(v, float) for v in inputs.values()]) if inputs else None
        y = np.empty((N, len(outs)))
        for k in range(N):
            if cols is not None:
                set_typed(self.fmu, ins, cols[k])
            y[k] = get_typed(self.fmu, outs)
            self.fmu.doStep(currentCommunicationPoint=k * W.TS, communicationStepSize=W.TS)
        return y

    def close(self):
        self.fmu.fmi2FreeInstance(self.fmu.component)
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture(scope="module")
def smooth_table(pset):
    tr = held_at_rest(load_smooth_trajectory(pset), pset)
    return swingup_definition(pset, tr, W.TVLQR_SIMULATION, "SwingUpLQRSmooth").table.values


def _sensors_qd(project_fmus, q: np.ndarray, params: dict[str, float]) -> np.ndarray:
    s = _Fmu(project_fmus / "Sensors.fmu", params)
    try:
        ins = {f"q[{i + 1}]": q[:, i] for i in range(9)}
        return s.run(ins, [f"qd_meas[{i + 1}]" for i in range(9)], q.shape[0])
    finally:
        s.close()


def test_dt1_filter_of_a_ramp_is_the_sampled_ramp_response():
    """(6.2) as printed has unit ramp gain: for q = t the filter gives qd_k = 1 - e^k,
    e = exp(-Ts/T1) (the sampled step response of the ramp through G(s) = s/(T1 s + 1));
    the printed c = (1 - e)/Ts is T1 (1 - e)/Ts = 0.9674 times the exact-ZOH c = 1/T1
    (sensors.py docstring), so the exact-ZOH ramp response is (1 - e^k) / 0.9674."""
    k = np.arange(200)
    e = np.exp(-W.TS / W.DT1_TIME_CONSTANT)
    q = (k * W.TS)[:, None]
    assert np.max(np.abs(dt1_filter(q)[:, 0] - (1 - e ** k))) < 1e-12
    gain = W.DT1_TIME_CONSTANT * (1 - e) / W.TS
    assert gain == pytest.approx(0.9674, abs=5e-5)
    assert np.max(np.abs(dt1_filter(q, exact_zoh=True)[:, 0] - (1 - e ** k) / gain)) < 1e-12


@pytest.mark.parametrize("params", [{"velocity_filter": 1.0},
                                    {"velocity_filter": 1.0, "T1": 0.005, "dt1_exact_zoh": 1.0}],
                         ids=["thesis-6.2", "T1=5ms-exactZOH"])
def test_dt1_filter_equals_the_sensors_fmu(project_fmus, smooth_table, params):
    """The smooth trajectory's q_d (and 50 held rows) as the true angles of the Sensors FMU
    (quantization and offsets off, started at rest): its qd_meas equals dt1_filter's to
    1e-12 rad/s on every joint (measured: bit for bit for the thesis's discretization)."""
    q = smooth_table[:, :9]
    fmu = _sensors_qd(project_fmus, np.vstack([q, np.repeat(q[-1:], 50, axis=0)]), params)
    off = dt1_filter(q, T1=params.get("T1", W.DT1_TIME_CONSTANT), exact_zoh=bool(params.get("dt1_exact_zoh")),
                     extra_samples=50)
    assert np.max(np.abs(fmu - off)) <= 1e-12
    assert np.max(np.abs(fmu)) > 1.0  # a real signal (the pendulum axes reach 11 rad/s)


def test_option_off_is_the_old_table_bit_for_bit(pset):
    """lag_matched=False (the default) builds SwingUpLQRFast's and SwingUpLQRSmooth's tables
    byte for byte as before the option (hashes of main's FMUs); the thesis's SwingUpLQR goes
    through the same code path (its FMU was not rebuilt by `cosim build`: generated code
    unchanged)."""
    for name, load in (("SwingUpLQRFast", load_fast_trajectory), ("SwingUpLQRSmooth", load_smooth_trajectory)):
        d = swingup_definition(pset, held_at_rest(load(pset), pset), W.TVLQR_SIMULATION, name)
        assert hashlib.sha256(data_file_bytes(d.table.values)).hexdigest() == OLD_TABLE_SHA256[name]


def test_lag_matched_table_changes_only_the_velocity_reference(smooth_table):
    """Rows 0..N-1: q_d, tau_d and K unchanged bit for bit; ceil(20 T1 / Ts) = 300 rows appended
    (the last row repeated: q_d, tau_d, K); qd_d = the filter of q_d, which lags the true
    qd_d by at most T1 max|qdd_d| plus one step (the first-order lag of G(s) on a signal whose
    acceleration is bounded) and decays to below 1e-8 of its value at t1 by the last row."""
    lag = lag_matched_table(smooth_table)
    N = smooth_table.shape[0]
    M = lag.shape[0] - N
    assert M == round(LAG_HOLD_TIME_CONSTANTS * W.DT1_TIME_CONSTANT / W.TS) == 300
    assert lag.shape[1] == N_TABLE
    keep = np.r_[0:9, 18:N_TABLE]
    assert np.array_equal(lag[:N, keep], smooth_table[:, keep])
    assert np.array_equal(lag[N:, keep], np.repeat(smooth_table[-1:, keep], M, axis=0))
    assert np.array_equal(lag[:, 9:18], dt1_filter(smooth_table[:, :9], extra_samples=M))
    qd = smooth_table[:, 9:18]
    qdd = np.max(np.abs(np.diff(qd, axis=0)), axis=0) / W.TS
    lagerr = np.max(np.abs(lag[:N, 9:18] - qd), axis=0)
    assert np.all(lagerr <= W.DT1_TIME_CONSTANT * qdd + qdd * W.TS + 1e-9)
    assert np.max(lagerr[:7]) > 0.1  # the lag the reference takes out: up to 0.62 rad/s (axis 5)
    assert np.max(np.abs(lag[-1, 9:18])) <= 1e-8 * np.max(np.abs(lag[N - 1, 9:18]))


def test_fmu_reference_is_the_sensors_output_on_the_nominal_trajectory(project_fmus, smooth_table):
    """SwingUpLQRSmoothLag's qd_d outputs over its 821 rows equal the Sensors FMU's qd_meas
    (thesis defaults, D-T1 on) fed with the FMU's own q_d outputs: along the nominal
    trajectory the TVLQR's velocity error is zero (to 1e-12) despite the filter's lag."""
    tv = _Fmu(project_fmus / "SwingUpLQRSmoothLag.fmu")
    try:
        N = smooth_table.shape[0] + 300
        y = tv.run({}, [f"q_d[{i + 1}]" for i in range(9)] + [f"qd_d[{i + 1}]" for i in range(9)], N)
    finally:
        tv.close()
    assert np.array_equal(y[:smooth_table.shape[0], :9], smooth_table[:, :9])
    qd_meas = _sensors_qd(project_fmus, y[:, :9], {"velocity_filter": 1.0})
    assert np.max(np.abs(y[:, 9:] - qd_meas)) <= 1e-12


def test_lag_matched_smooth_swingup_under_the_sensors(project_fmus, tmp_path):
    """thesis-swingup-sensors (14-bit q8, q9, D-T1 with T1 = 15 ms) for 3 s with
    SwingUpLQRSmoothLag: no Table A.1 limit broken (SwingUpLQRSmooth: axes 6, 7 at 1.75 x,
    1.13 x, test_fast_swingup.py), every joint error below 0.5 deg (measured 0.34, axis 6),
    feedback torque below 1 N m (0.48); `finished` 5 T1 = 75 ms after t1 = 0.52 s, so the
    switch (4.30) comes at 0.595 s and the pendulum stays within 0.2 deg after it (0.13 deg;
    with the t1 parameter at 0.52 s the switch at 0.52 s, the filter not settled, costs a
    3.1 deg transient: the thesis's 2 deg tolerance broken)."""
    from cosim.results import run_scenario

    def run(extra: str):
        f = tmp_path / f"s{len(extra)}.toml"
        f.write_text('extends = "thesis-swingup-sensors"\nname = "smooth-lag-sensors"\nstop_time = 3.0\n'
                     '[fmus.swingup]\nfile = "SwingUpLQRSmoothLag.fmu"\n' + extra)
        return run_scenario(f, tmp_path / f.stem, quiet=True, fmu_dir=project_fmus, plots=False).metrics

    m = run("")
    assert m["diverged"] is False and m["balanced"] is True
    assert m["limit_violations"] == []
    assert max(m["swingup_max_joint_error_deg"]) < 0.5
    assert m["swingup_max_feedback_torque_nm"] < 1.0
    assert m["switch_time_s"] == pytest.approx(0.52 + 5 * W.DT1_TIME_CONSTANT, abs=1e-6)
    assert max(m["max_pendulum_deflection_deg"]) < 0.2 and m["swingup_success"] is True
    early = run("parameters = { t1 = 0.52 }\n")
    assert early["switch_time_s"] == pytest.approx(0.52, abs=1e-6)
    assert max(early["max_pendulum_deflection_deg"]) == pytest.approx(3.07, abs=0.05)
    assert early["swingup_success"] is False and early["limit_violations"] == []


def test_lag_matched_finish_time(pset):
    """The lag-matched definition's t1 default is the trajectory's end + 5 T1 = 0.595 s (75
    samples); the option off keeps the trajectory's end (0.52 s)."""
    tr = held_at_rest(load_smooth_trajectory(pset), pset)
    on = swingup_definition(pset, tr, W.TVLQR_SIMULATION, "a", lag_matched=True)
    off = swingup_definition(pset, tr, W.TVLQR_SIMULATION, "b")

    def t1(d):
        return next(float(v.start) for v in d.parameters if v.name == "t1")

    assert t1(off) == float(tr.t[-1]) == 0.52
    assert t1(on) == pytest.approx(0.52 + 0.075, abs=1e-12)
