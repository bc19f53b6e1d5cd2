"""The fused FMU (cosim export --fmu): one FMI 2.0 CS FMU of a scenario's components.

Bit-identity is the claim: the fused step makes the same runtime-core calls with the same
values as the master through the separate FMUs, compiled from the same sources with the
same flags, so every recorded number must be *equal* (not close), in our master and in
fmpy's own CS loop (the fused FMU steps its components by exactly Ts, so fmpy's
t_{k+1} - t_k step sizes, 1 ulp off 1 ms, do not matter).
"""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.export import ExportError
from cosim.export.fused import build_fused
from cosim.export.system import fused_system
from cosim.master import FmuError, simulate
from cosim.resolve import read_model
from cosim.scenario import FmuSpec, resolve

from .conftest import CONTROLLERS


def _alone(s, fmu, name="loop"):
    """The scenario with only the fused FMU, recording the same variables."""
    rec = [((name, f"{f}.{v}"), k) for (f, v), k in s.record]
    return dataclasses.replace(s, fmus={name: FmuSpec(name, str(fmu))}, connections=[],
                               record=rec, metrics={})


def test_fused_loop_in_fmpy_equals_cosim_run_bit_for_bit(fused_loop, master_gs):
    """fmpy.simulate_fmu (CS) of the whole loop fused: the pendulum swings up and balances,
    and every recorded variable equals the master's run of the separate FMUs exactly."""
    from fmpy import simulate_fmu

    res = simulate_fmu(str(fused_loop), stop_time=10.0, step_size=0.001, output_interval=0.001,
                       output=master_gs.names)
    assert len(res) == len(master_gs.time) == 10001
    np.testing.assert_array_equal(res["time"], master_gs.time)
    for j, n in enumerate(master_gs.names):
        np.testing.assert_array_equal(res[n], master_gs.values[:, j], err_msg=n)
    # and it is the thesis's loop (5.2): switched to the cascade, pendulum within 3.2 deg
    # through both pulses (thesis 3.1 deg), upright at the end
    phase = res["supervisor.phase"]
    assert phase[-1] == 2.0
    after = res["time"] > res["time"][np.argmax(phase > 0.5)] + 0.2
    assert np.degrees(np.max(np.abs(res["plant.q[8]"][after]))) < 3.2
    assert abs(np.degrees(res["plant.q[8]"][-1])) < 1.0


def test_fused_loop_in_the_master_is_bit_identical(fused_loop, resolved, master_gs):
    s = resolved.scenario
    res = simulate(resolve(_alone(s, fused_loop)))
    for n in master_gs.names:
        np.testing.assert_array_equal(res.get("loop." + n), master_gs.get(n), err_msg=n)


def test_c_driver_of_the_sweep_limit_reproduces_cosim_run_bit_for_bit(fused_loop, master_gs):
    """benchmarks/fused_steps.c (the figure `cosim bench export` reports as the FMU compute
    floor, docs/sweeps.md): instantiate, initialize, 10 000 fmi2DoStep calls and nothing else
    end on exactly the values of `cosim run`'s last row, so the time it measures is the time
    of the same computation."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from bench_export import c_driver_run

    from fmpy import read_model_description

    real = {v.name for v in read_model_description(str(fused_loop)).modelVariables if v.type == "Real"}
    names = [n for n in master_gs.names if n in real]
    assert len(names) >= 80  # q, qd, tau, the controllers' outputs: nearly every recorded column
    out = c_driver_run(fused_loop, 10000, 1e-3, names)
    assert out["steps"] == 10000 and out["us_per_step"] > 0
    np.testing.assert_array_equal(np.array(out["final"]), [master_gs.get(n)[-1] for n in names])


def test_parameters_are_the_components_under_prefixed_names(fused_loop, resolved, master_gs):
    """plant.m[9] etc. with unit and description; start values = the scenario's values;
    setting one in the fused FMU does what setting it in the component does."""
    from fmpy import simulate_fmu

    info = read_model(fused_loop)
    v = info.variables
    plant = resolved.models["plant"].variables
    assert v["plant.m[9]"].causality == "parameter"
    assert v["plant.m[9]"].unit == plant["m[9]"].unit == "kg"
    assert plant["m[9]"].description in v["plant.m[9]"].description
    assert float(v["plant.m[9]"].start) == float(plant["m[9]"].start)
    # the scenario's values (thesis-stabilization.toml), not the FMUs' defaults
    assert float(v["supervisor.T_f"].start) == 0.1
    assert float(v["disturbance.t_start[2]"].start) == 8.0
    assert v["sensors.velocity_filter"].type == "Boolean" and v["sensors.velocity_filter"].start == "false"
    assert float(v["Ts"].start) == 0.001
    assert float(v["plant.h_int"].start) == float(plant["h_int"].start)
    # everything the scenario records is a variable of the fused FMU
    assert all(f"{f}.{n}" in v for (f, n), _ in resolved.scenario.record)
    # a parameter set in the fused FMU == the same parameter set in the scenario
    s = dataclasses.replace(resolved.scenario, stop_time=0.3, fmus=dict(resolved.scenario.fmus))
    spec = s.fmus["plant"]
    s.fmus["plant"] = dataclasses.replace(spec, parameters={**spec.parameters, "m[9]": 0.25},
                                          parameter_keys={**spec.parameter_keys, "m[9]": "m[9]"})
    ref = simulate(resolve(s, fmu_dir=resolved.fmu_paths["plant"].parent))
    res = simulate_fmu(str(fused_loop), stop_time=0.3, step_size=0.001, output_interval=0.001,
                       start_values={"plant.m[9]": 0.25}, output=["plant.q[8]", "plant.tau[2]"])
    np.testing.assert_array_equal(res["plant.q[8]"], ref.get("plant.q[8]"))
    np.testing.assert_array_equal(res["plant.tau[2]"], ref.get("plant.tau[2]"))
    # the change matters: the default mass gives another torque
    assert np.max(np.abs(ref.get("plant.tau[2]") - master_gs.get("plant.tau[2]")[:301])) > 1e-6


def test_fused_fmu_passes_fmpy_and_cosim_validation(fused_loop, fused_controller):
    from fmpy.validation import validate_fmu as fmpy_validate

    from fmu_build.validate import validate_fmu  # `cosim validate`: fmpy's + behaviour

    for f in (fused_loop, fused_controller):
        assert fmpy_validate(str(f)) == []
        assert validate_fmu(f) == []
        with zipfile.ZipFile(f) as zf:
            names = zf.namelist()
        # the sources to rebuild it elsewhere: one runtime core, the composite layer
        assert {"sources/runtime.c", "sources/composite.c", "sources/fused_model.c",
                "sources/CMakeLists.txt"} <= set(names)
        assert sum(n.endswith("/runtime.c") for n in names) == 1


def test_controller_fmu_has_one_feedthrough_hop(fused_controller):
    """Inputs: the plant's q, qd (into sensors); supervisor.tau depends on them, the
    trajectory outputs of the TVLQR depend on no input."""
    info = read_model(fused_controller)
    inputs = sorted(info.inputs)
    assert inputs == sorted([f"sensors.q[{i}]" for i in range(1, 10)]
                            + [f"sensors.qd[{i}]" for i in range(1, 10)])
    assert info.feedthrough["supervisor.tau[1]"] == frozenset(inputs)
    assert info.feedthrough["swingup.q_d[1]"] == frozenset()
    assert "supervisor.tau_su[1]" in info.outputs  # internal connections stay observable


def test_fused_controllers_are_stable_under_jacobi(fused_controller, resolved, master_gs):
    """plant + fused controller + disturbance: bit-identical to the master in Gauss-Seidel;
    under Jacobi (one step of delay for the one hop) the whole scenario still swings up,
    switches and balances through both pulses, while the separate FMUs diverge."""
    s = fused_system(resolved.scenario, fused_controller, CONTROLLERS)
    r = resolve(s, fmu_dir=resolved.fmu_paths["plant"].parent)
    gs = simulate(r)
    for n in master_gs.names:
        np.testing.assert_array_equal(gs.get(n.replace("swingup.", "controller.swingup.")
                                             .replace("cascade.", "controller.cascade.")
                                             .replace("supervisor.", "controller.supervisor.")),
                                      master_gs.get(n), err_msg=n)
    jac = simulate(r, coupling="jacobi")
    phase = jac.get("controller.supervisor.phase")
    assert phase[-1] == 2.0
    t_switch = jac.time[np.argmax(phase > 0.5)]
    # the step of delay shifts the switch (2.32 s Gauss-Seidel) by less than 0.3 s
    assert abs(t_switch - master_gs.time[np.argmax(master_gs.get("supervisor.phase") > 0.5)]) < 0.3
    after = jac.time > t_switch + 0.2
    assert np.degrees(np.max(np.abs(jac.get("plant.q[8]")[after]))) < 3.5
    with pytest.raises(FmuError, match="non-finite"):
        simulate(resolved, coupling="jacobi", stop_time=0.5)


def test_third_party_fmus_cannot_be_fused_and_are_named(fused_controller, resolved, tmp_path):
    s = fused_system(resolved.scenario, fused_controller, CONTROLLERS)
    r = resolve(s, fmu_dir=resolved.fmu_paths["plant"].parent)
    with pytest.raises(ExportError, match=r"controller: controller.fmu .*not built by this "
                       r"project's fmu_build"):
        build_fused(r, tmp_path / "again.fmu")
    assert list(tmp_path.iterdir()) == []


def test_bad_output_paths_and_names(resolved, tmp_path):
    foreign = tmp_path / "foreign.fmu"
    foreign.write_bytes(b"not ours")
    with pytest.raises(ExportError, match="exists and is not an export of cosim"):
        build_fused(resolved, foreign, only=["sensors", "swingup"])
    assert foreign.read_bytes() == b"not ours"
    with pytest.raises(ExportError, match="--only names nope, which is not a component"):
        build_fused(resolved, tmp_path / "x.fmu", only=["sensors", "nope"])
    with pytest.raises(ExportError, match="does not exist"):
        build_fused(resolved, tmp_path / "no" / "x.fmu")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["foreign.fmu"]  # nothing half-written


def test_cli_export_missing_fmus_is_a_clear_error(tmp_path, capsys):
    from cosim.cli import main

    out = tmp_path / "x.fmu"
    rc = main(["export", "thesis-stabilization", "--fmu", str(out), "--fmu-dir",
               str(tmp_path / "empty"), "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "SphericalPendulumRobot.fmu" in err and "does not exist" in err
    assert not out.exists()


def test_longer_communication_steps_reset_and_bad_steps(fused_loop, master_gs):
    """A communication step of 2 Ts is two fused steps (the master's 1 ms run, every second
    row, exactly); fmi2Reset starts over identically; a step that is not a multiple of Ts is
    an fmi2Error that says so."""
    import shutil

    from fmpy import extract, read_model_description, simulate_fmu
    from fmpy.fmi1 import FMICallException

    from fmu_build.validate import LogCapture, open_instance

    res = simulate_fmu(str(fused_loop), stop_time=1.0, step_size=0.002, output_interval=0.002,
                       output=["plant.q[8]", "plant.tau[4]"])
    np.testing.assert_array_equal(res["plant.q[8]"], master_gs.get("plant.q[8]")[:1001:2])
    np.testing.assert_array_equal(res["plant.tau[4]"], master_gs.get("plant.tau[4]")[:1001:2])

    md = read_model_description(str(fused_loop))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(fused_loop))
    log = LogCapture()
    fmu = open_instance(unzip, md, "CS", log)

    def run(n):
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for k in range(n):
            fmu.doStep(currentCommunicationPoint=k * 0.001, communicationStepSize=0.001)
        return fmu.getReal([vr["plant.q[8]"], vr["plant.qd[8]"]])

    first = run(50)
    fmu.reset()
    assert run(50) == first
    assert first[0] == master_gs.get("plant.q[8]")[50]
    with pytest.raises(FMICallException):
        fmu.doStep(currentCommunicationPoint=0.05, communicationStepSize=0.0015)
    assert "communication step 0.0015 s is not a multiple of the fused step Ts" in log.text()
    fmu.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)


def test_fused_fmu_default_experiment_is_the_scenarios_interval(fused_loop, fused_loop3, resolved):
    """Issue 19 item 16: without a StopTime fmpy.simulate_fmu simulated 1 s of the 10 s
    scenario; the DefaultExperiment now holds the scenario's start, stop and step."""
    from fmpy import read_model_description

    s = resolved.scenario
    for fmu in (fused_loop, fused_loop3):
        de = read_model_description(str(fmu)).defaultExperiment
        assert (float(de.startTime), float(de.stopTime), float(de.stepSize)) == (
            s.start_time, s.stop_time, s.step_size) == (0.0, 10.0, 0.001)
