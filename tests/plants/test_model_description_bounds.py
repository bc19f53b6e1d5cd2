"""Model descriptions an importer can trust (issue 12, item 3): min/max in modelDescription.xml
are exactly the bounds the FMU enforces, sampled controller outputs are discrete, dimensioned
signals carry units, the pendulum angles say so, and the shipped CMakeLists builds Release.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import pytest
from fmpy import extract, read_model_description

from fmu_build.checks import POSITIVE, Range
from fmu_build.validate import LogCapture, open_instance, status_of

ROOT = Path(__file__).resolve().parents[2]
FMUS = ROOT / "build" / "fmus"


@pytest.mark.parametrize("lo, hi, inside, outside", [
    (0.0, None, [0.0, 5e-324, 1e300], [-5e-324, -1.0, -math.inf]),
    (POSITIVE, None, [5e-324, 1.0], [0.0, -0.0, -1.0]),
    (0.0, 1.0, [0.0, 1.0, 0.5], [math.nextafter(1.0, 2.0), -5e-324]),
    (2.5, None, [2.5, 3.0], [math.nextafter(2.5, 0.0)]),
])
def test_bound_checks_hold_exactly_on_the_declared_closed_interval(lo, hi, inside, outside):
    s = ca.SX.sym("s")
    f = ca.Function("c", [s], [ca.vertcat(*[e for e, _ in Range(expr=s, name="s", lo=lo, hi=hi).conditions()])])
    for v in inside:
        assert all(float(c) > 0 for c in ca.vertsplit(f(v))), v
    for v in outside:
        assert not all(float(c) > 0 and math.isfinite(float(c)) for c in ca.vertsplit(f(v))), v


def _bounded_parameters(md):
    return [v for v in md.modelVariables if v.causality == "parameter" and (v.min is not None or v.max is not None)]


@pytest.mark.parametrize("fmu_name", ["SphericalPendulumRobotElastic", "SphericalPendulumRobotQuasiStatic",
                                      "Sensors", "Supervisor"])
def test_every_declared_bound_is_the_runtime_check(fmu_name):
    """At each declared min/max no range check fires (the FMU may still reject the physics,
    e.g. infinite motor rest angles at K = 5e-324); one ulp outside it returns fmi2Error and
    logs the parameter's range."""
    path = FMUS / f"{fmu_name}.fmu"
    md = read_model_description(str(path))
    bounded = _bounded_parameters(md)
    assert bounded
    d = extract(str(path))
    try:
        for v in bounded:
            for bound, direction in ((v.min, -math.inf), (v.max, math.inf)):
                if bound is None:
                    continue
                bound = float(bound)
                integer = v.type == "Integer"  # the nearest integer outside instead of one ulp
                outside = bound + (1 if direction > 0 else -1) if integer else math.nextafter(bound, direction)
                for value, ok in ((bound, True), (outside, False)):
                    log = LogCapture()
                    fmu = open_instance(d, md, "CS", log)
                    fmu.setupExperiment(startTime=0)
                    fmu.enterInitializationMode()
                    if integer:
                        fmu.setInteger([v.valueReference], [int(value)])
                    else:
                        fmu.setReal([v.valueReference], [value])
                    status = status_of(fmu.exitInitializationMode)
                    fired = f"{v.name} must" in log.text()
                    assert fired != ok, (v.name, value, log.text())
                    if not ok:
                        assert status == 3
                    fmu.freeInstance()
    finally:
        shutil.rmtree(d, ignore_errors=True)


def test_parameter_ranges_reach_the_xml():
    md = read_model_description(str(FMUS / "SphericalPendulumRobotElastic.fmu"))
    by_name = {v.name: v for v in md.modelVariables}
    assert float(by_name["K_tau[1]"].min) == 0.0 and float(by_name["fv[9]"].min) == 0.0
    assert float(by_name["m[9]"].min) == POSITIVE and float(by_name["K[1]"].min) == POSITIVE
    sensors = {v.name: v for v in read_model_description(str(FMUS / "Sensors.fmu")).modelVariables}
    assert sensors["quantize[8]"].type == "Boolean" and sensors["quantize[8]"].min is None
    assert sensors["encoder_bits"].type == "Integer" and int(sensors["encoder_bits"].min) == 1


@pytest.mark.parametrize("fmu_name", ["Sensors", "CascadeStabilizer", "Supervisor", "Disturbance"])
def test_sampled_controller_outputs_are_discrete(fmu_name):
    md = read_model_description(str(FMUS / f"{fmu_name}.fmu"))
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert outputs and {v.variability for v in outputs} == {"discrete"}


def test_cascade_error_signals_have_units_per_entry():
    vars_ = {v.name: v for v in read_model_description(str(FMUS / "CascadeStabilizer.fmu")).modelVariables}
    assert [vars_[f"e_z[{k}]"].unit for k in range(1, 7)] == ["m"] * 3 + ["1"] * 3
    assert [vars_[f"e_zd[{k}]"].unit for k in range(1, 7)] == ["m/s"] * 3 + ["rad/s"] * 3
    # gain units: (m/s2) / unit of the fed-back quantity
    assert [vars_[f"k_q9[{k}]"].unit for k in range(1, 6)] == ["m/s2.rad", "m/s.rad", "1/s2", "1/s", "1/s3"]


@pytest.mark.parametrize("fmu_name", ["SphericalPendulumRobot", "SphericalPendulumRobotQuasiStatic",
                                      "SphericalPendulumCartesian"])
def test_pendulum_angles_are_named_as_such(fmu_name):
    vars_ = {v.name: v for v in read_model_description(str(FMUS / f"{fmu_name}.fmu")).modelVariables}
    for name in ("q[8]", "qd[8]", "q0[8]"):
        assert "pendulum angle 1" in vars_[name].description
    for name in ("q[9]", "qd[9]", "qd0[9]"):
        assert "pendulum angle 2" in vars_[name].description


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_shipped_cmakelists_configures_release_by_default(tmp_path):
    d = Path(extract(str(FMUS / "SphericalPendulumCartesian.fmu"), unzipdir=str(tmp_path / "fmu")))
    build = tmp_path / "build"
    r = subprocess.run(["cmake", "-S", str(d / "sources"), "-B", str(build)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    cache = (build / "CMakeCache.txt").read_text()
    assert "CMAKE_BUILD_TYPE:STRING=Release" in cache
