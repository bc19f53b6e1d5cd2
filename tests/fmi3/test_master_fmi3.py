"""The co-simulation master on FMI 3.0 FMUs: the shipped scenarios give the same time series as
on the FMI 2.0 FMUs (bit for bit: one core, whole-array gets and sets in the same order), in the C
kernel and the Python loop, with both versions mixed, through an InstancePool (fmi3Reset); FMI 3
FMUs the master cannot run are scenario errors naming the file."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.api import load_scenario
from cosim.master import InstancePool, Master
from cosim.resolve import resolve
from cosim.scenario_schema import ScenarioError

from .conftest import ROOT

LOOP_FMUS = ["SphericalPendulumRobot", "Sensors", "SwingUpLQR", "CascadeStabilizer", "Supervisor",
             "Disturbance"]


@pytest.fixture(scope="module")
def dirs(fmu2, fmu3):
    for n in LOOP_FMUS:
        fmu2(n)
        fmu3(n)
    return ROOT / "build" / "fmus", ROOT / "build" / "fmus3"


def _run(scenario, fmu_dir, **kw):
    stop = kw.pop("stop_time", None)
    return Master(resolve(scenario, fmu_dir=fmu_dir), **kw).run(stop_time=stop)


def _same(r3, r2):
    assert r3.names == r2.names and r3.units == r2.units
    np.testing.assert_array_equal(r3.time, r2.time)
    np.testing.assert_array_equal(r3.values, r2.values)  # bit for bit


def test_default_scenario_on_fmi3_fmus_equals_the_fmi2_run(dirs):
    d2, d3 = dirs
    s = load_scenario("thesis-stabilization")  # what `cosim run` runs
    r2, r3 = _run(s, d2), _run(s, d3)
    assert r3.loop == r2.loop == "c" and r3.complete
    assert any("fmi3GetFloat64 [q[1..9], qd[1..9]" in line for line in r3.plan)
    assert not any("fmi2" in line for line in r3.plan)
    _same(r3, r2)
    # the run did something: the pendulum swung up and the disturbance pulses moved it
    q8 = r3.get("plant.q[8]")
    assert np.ptp(q8) > 1.0 and r3.values.shape[0] == s.n_steps // s.record_interval + 1
    # the Python loop (the reference) on FMI 3 FMUs, the first second
    _same(_run(s, d3, fast=False, stop_time=1.0), _run(s, d2, stop_time=1.0))


def test_swingup_with_sensor_models_on_fmi3_equals_fmi2(dirs):
    """Quantization and the D-T1 filter (array parameters quantize[1..9], q_offset[1..9]) and a
    scenario that sets single elements of arrays."""
    d2, d3 = dirs
    s = load_scenario("thesis-swingup-sensors")
    _same(_run(s, d3, stop_time=2.0), _run(s, d2, stop_time=2.0))


def test_fmi2_and_fmi3_fmus_mixed_in_one_scenario(dirs, tmp_path):
    d2, d3 = dirs
    p = tmp_path / "mixed.toml"
    p.write_text(f'system = "sip-loop"\nname = "mixed"\nstop_time = 1.5\n'
                 f'[fmus.plant]\nfile = "{d3 / "SphericalPendulumRobot.fmu"}"\n'
                 f'[fmus.supervisor]\nfile = "{d3 / "Supervisor.fmu"}"\n')
    mixed = _run(load_scenario(str(p)), d2)
    assert any(line.startswith("plant: fmi3") for line in mixed.plan)
    assert any(line.startswith("sensors: fmi2") for line in mixed.plan)
    _same(mixed, _run(load_scenario("thesis-stabilization"), d2, stop_time=1.5))


def test_instance_pool_resets_fmi3_instances_between_runs(dirs):
    d2, d3 = dirs
    s = load_scenario("thesis-stabilization")
    m = Master(resolve(s, fmu_dir=d3))
    pool = InstancePool()
    try:
        first = m.run(stop_time=0.5, pool=pool)
        second = m.run(stop_time=0.5, pool=pool)  # fmi3Reset, not a new instance
    finally:
        pool.close()
    _same(second, first)
    _same(first, _run(s, d2, stop_time=0.5))


def _copy_fmu(src, dst, *, drop=(), edit=None):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if any(item.filename.startswith(d) for d in drop):
                continue
            data = zin.read(item.filename)
            if edit and item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)


def _scenario_with_plant(tmp_path, plant):
    p = tmp_path / "bad.toml"
    p.write_text(f'system = "sip-loop"\nname = "bad"\nstop_time = 1.0\n[fmus.plant]\nfile = "{plant}"\n')
    return load_scenario(str(p))


def test_fmi3_fmus_the_master_cannot_run_are_scenario_errors(dirs, tmp_path):
    import re

    d2, d3 = dirs
    src = d3 / "SphericalPendulumRobot.fmu"
    me_only = tmp_path / "MeOnly.fmu"
    _copy_fmu(src, me_only, edit=lambda x: re.sub(r"\s*<CoSimulation [^>]*/>", "", x))
    with pytest.raises(ScenarioError) as e:
        resolve(_scenario_with_plant(tmp_path, me_only), fmu_dir=d2)
    msg = str(e.value)
    assert "fmus.plant.file" in msg and "is FMI 3.0 without Co-Simulation" in msg
    assert "an FMI 2.0 or 3.0 Co-Simulation FMU" in msg

    no_binary = tmp_path / "NoBinary.fmu"
    _copy_fmu(src, no_binary, drop=("binaries/",))
    with pytest.raises(ScenarioError) as e:
        resolve(_scenario_with_plant(tmp_path, no_binary), fmu_dir=d2)
    msg = str(e.value)
    assert "fmus.plant.file" in msg and "NoBinary.fmu has no binaries/" in msg
    assert "SphericalPendulumRobot.so" in msg and "no binary for this platform" in msg


def test_cosim_run_fmi3_option(dirs, tmp_path, capsys):
    """`cosim run --fmi 3` is `--fmu-dir build/fmus3`; with another --fmu-dir it is refused."""
    from cosim.cli import _parser

    args = _parser().parse_args(["run", "--fmi", "3", "--fmu-dir", "elsewhere"])
    from cosim.commands import _run as run_command

    assert run_command(args) == 2
    assert "--fmi 3 runs on build/fmus3" in capsys.readouterr().err
    assert _parser().parse_args(["run"]).fmi_version is None


def test_terminate_simulation_from_fmi3_do_step_stops_the_run_with_a_clear_error():
    """fmi3DoStep returning fmi3OK with terminateSimulation = true: the C kernel stops at that
    step (its own code 6, not an FMI status) and the instance reports it as an FmuError."""
    import ctypes
    from collections import deque
    from ctypes import POINTER, c_bool, c_double, c_int, c_void_p

    from cosim import fastloop
    from cosim.master import FmuError, _Instance3

    lib = fastloop.load()
    if lib is None:
        pytest.skip(fastloop.unavailable_reason())
    STEP3 = ctypes.CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_bool, POINTER(c_bool),
                             POINTER(c_bool), POINTER(c_bool), POINTER(c_double))
    calls = []

    def do_step(comp, t, h, no_set, event, terminate, early, last):
        calls.append(t)
        terminate[0] = len(calls) == 3
        last[0] = t + h
        return 0

    fn = STEP3(do_step)
    bus, rec_idx = np.zeros(1), np.zeros(0, dtype=np.intp)
    times, rec = np.zeros(11), np.zeros((11, 0))
    kern = fastloop.Kernel(lib, [], [], [], [(fn, 1, 3)], bus, rec_idx, times, rec, 0.0, 0.1, 1,
                           10, jacobi=False)
    assert kern.run(0, 10) == fastloop.TERMINATE
    assert kern.plan.err_list == 3 and kern.plan.k == 2 and calls == [0.0, 0.1, 0.2]

    inst = object.__new__(_Instance3)  # the reporting only: no FMU loaded
    inst.name, inst.path, inst.messages = "ctrl", Path("Ctrl.fmu"), deque()
    inst._flags = (c_bool * 3)()
    with pytest.raises(FmuError, match="fmi3DoStep.h = 0.1. at t = 0.2 s failed: the FMU set "
                                       "terminateSimulation"):
        inst.check(fastloop.TERMINATE, "fmi3DoStep(h = 0.1)", 0.2)
    inst._flags[1] = True  # the Python loop: status fmi3OK, flag set
    with pytest.raises(FmuError, match="terminateSimulation"):
        inst.check(0, "fmi3DoStep(h = 0.1)", 0.2)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["thesis-swingup", "thesis-open-loop", "thesis-experiment-gains",
                                  "thesis-experiment-friction", "thesis-calibration-offsets"])
def test_shipped_scenarios_on_fmi3_equal_fmi2_full_length(fmu2, fmu3, name):
    from fmu_catalog.build import FMU_NAMES

    for n in FMU_NAMES:
        fmu2(n)
        fmu3(n)
    s = load_scenario(name)
    _same(_run(s, ROOT / "build" / "fmus3"), _run(s, ROOT / "build" / "fmus"))


def test_export_refuses_fmi3_fmus_with_a_clear_error(dirs, tmp_path, capsys):
    """Both exports are built from FMI 2.0 FMUs (the fused FMU itself can be FMI 3.0, with
    --fmi 3): exporting from build/fmus3 is refused before anything is written."""
    from cosim.cli import _parser
    from cosim.commands import export

    d2, d3 = dirs
    out = tmp_path / "loop.ssp"
    args = _parser().parse_args(["export", "thesis-stabilization", "--ssp", str(out),
                                 "--fmu-dir", str(d3), "--quiet"])
    assert export(args) == 2
    err = capsys.readouterr().err
    assert "the export is built from FMI 2.0 FMUs; FMI 3.0: plant (" in err
    assert "SphericalPendulumRobot.fmu" in err and not out.exists()
