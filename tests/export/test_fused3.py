"""The fused FMU as FMI 3.0 (cosim export --fmu --fmi 3): the same fused sources and model
table as the FMI 2.0 one under the FMI 3 API layer (fmi3.c), so its numbers must be *equal* to
the FMI 2 fused FMU's and to the master's run of the separate FMUs, not close."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from cosim.export.system import fused_system
from cosim.master import simulate
from cosim.resolve import read_model
from cosim.scenario import resolve

from ..fmi3.test_fmi3_fmus import _Log, _slave3, _status
from .conftest import CONTROLLERS, ROOT, SCENARIO
from .test_fused import _alone

STOP = 3.0  # s: the swing-up, up to the switch at 2.32 s and past it
N = 3001    # samples of 1 ms in [0, STOP]


def _series(path, stop=STOP, **kw) -> np.ndarray:
    return simulate_fmu(str(path), stop_time=stop, step_size=0.001, output_interval=0.001, **kw)


def test_fmi3_fused_fmu_passes_fmpy_and_cosim_validation(fused_loop3, fused_controller3):
    from fmpy.validation import validate_fmu as fmpy_validate

    from fmu_build.fmu import _platform_fmi3  # FMI 3 platform tuple, e.g. x86_64-linux
    from fmu_build.validate import validate_fmu  # `cosim validate`

    import zipfile
    from pathlib import Path

    import fmpy
    from lxml import etree

    # fmpy does not check sources/buildDescription.xml: its FMI 3 schema does
    xsd = Path(fmpy.__file__).parent / "schema" / "fmi3" / "fmi3BuildDescription.xsd"
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    for f in (fused_loop3, fused_controller3):
        assert fmpy_validate(str(f)) == []
        assert validate_fmu(f) == []
        md = read_model_description(str(f))
        assert md.fmiVersion == "3.0" and md.coSimulation and not md.modelExchange
        with zipfile.ZipFile(f) as zf:
            names = set(zf.namelist())
            build = etree.fromstring(zf.read("sources/buildDescription.xml"))
        assert schema.validate(build), schema.error_log
        # it lists every C file to compile: one runtime core under fmi3.c, no fmi2.c
        listed = {e.get("name") for e in build.iter("SourceFile")}
        assert {"runtime.c", "fused_fmi3.c", "composite.c", "fused_model.c"} <= listed
        assert {n for n in names if n.startswith("sources/") and n.endswith(".c")} == \
            {f"sources/{n}" for n in listed} | {"sources/fmi3.c"}  # fmi3.c via fused_fmi3.c
        assert not any("fmi2" in n for n in names)
        assert f"binaries/{_platform_fmi3()}/{md.coSimulation.modelIdentifier}.so" in names


def test_fmi3_fused_fmu_has_the_fmi2_variables_one_for_one(fused_loop3, fused_loop):
    """Component variables stay prefixed scalars: names, value references, types (Float64 for
    Real), causality and start values are the FMI 2 fused FMU's."""
    v3 = read_model_description(str(fused_loop3)).modelVariables
    v2 = read_model_description(str(fused_loop)).modelVariables
    types = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
    assert [(v.name, v.valueReference, v.type, v.causality, v.variability) for v in v3] == \
        [(v.name, v.valueReference, types[v.type], v.causality, v.variability) for v in v2]
    assert all(not getattr(v, "shape", None) for v in v3)
    assert [str(v.start) for v in v3] == [str(v.start) for v in v2]
    # the master's dependency reading: each output depends on the same inputs
    assert read_model(fused_loop3).feedthrough == read_model(fused_loop).feedthrough


def test_fmi3_fused_loop_in_fmpy_equals_the_fmi2_fused_loop_bit_for_bit(fused_loop3, fused_loop,
                                                                        master_gs):
    r3, r2 = _series(fused_loop3), _series(fused_loop)
    assert r3.dtype.names == r2.dtype.names and len(r3) == N
    for n in r2.dtype.names:
        np.testing.assert_array_equal(r3[n], r2[n], err_msg=n)
    # and both are the master's run of the separate FMUs, which swings up and switches
    np.testing.assert_array_equal(r3["plant.q[8]"], master_gs.get("plant.q[8]")[:N])
    assert r3["supervisor.phase"][-1] == 2.0


def test_fmi3_fused_controller_in_fmpy_equals_the_fmi2_one(fused_controller3, fused_controller,
                                                           master_gs):
    """The --only controller subset driven by the plant's recorded q, qd of the loop."""
    t = master_gs.time[:N]
    names = [f"sensors.{b}[{i}]" for b in ("q", "qd") for i in range(1, 10)]
    sig = np.zeros(N, dtype=[("time", float)] + [(n, float) for n in names])
    sig["time"] = t
    for n in names:
        sig[n] = master_gs.get(n.replace("sensors.", "plant."))[:N]
    r3, r2 = _series(fused_controller3, input=sig), _series(fused_controller, input=sig)
    assert r3.dtype.names == r2.dtype.names
    for n in r2.dtype.names:
        np.testing.assert_array_equal(r3[n], r2[n], err_msg=n)
    assert np.ptp(r3["supervisor.tau[4]"]) > 1.0  # the swing-up's torques, not a quiet run


def test_fmi3_fused_fmus_in_the_master_equal_cosim_run(fused_loop3, fused_controller3, resolved,
                                                       master_gs):
    """`cosim run` of the separate FMUs == the master on the FMI 3 fused loop, and == plant +
    FMI 3 fused controller + disturbance (FMI 2 and 3 FMUs mixed), Gauss-Seidel."""
    s = dataclasses.replace(resolved.scenario, stop_time=STOP)
    loop = simulate(resolve(_alone(s, fused_loop3)))
    mixed = simulate(resolve(fused_system(s, fused_controller3, CONTROLLERS),
                             fmu_dir=resolved.fmu_paths["plant"].parent))
    for n in master_gs.names:
        ref = master_gs.get(n)[:N]
        np.testing.assert_array_equal(loop.get("loop." + n), ref, err_msg=n)
        inside = n.split(".")[0] in CONTROLLERS
        np.testing.assert_array_equal(mixed.get("controller." + n if inside else n), ref, err_msg=n)


def test_fmi3_fused_fmu_state_round_trip_is_bit_for_bit(fused_loop3, master_gs):
    """Saved at 0.3 s, serialized, and restored into the same instance and into a fresh one:
    both continuations to 0.4 s equal the first bit for bit, and the master's run; so does a
    run after fmi3Reset."""
    md = read_model_description(str(fused_loop3))
    outs = [v.valueReference for v in md.modelVariables
            if v.causality == "output" and v.type == "Float64"]
    vr = {v.name: v.valueReference for v in md.modelVariables}

    def run(fmu, k0, k1):
        rows = []
        for k in range(k0, k1):
            fmu.doStep(k * 0.001, 0.001)
            rows.append(fmu.getFloat64(outs))
        return np.array(rows)

    fmu = _slave3(fused_loop3)
    run(fmu, 0, 300)
    state = fmu.getFMUState()
    blob = fmu.serializeFMUState(state)
    fmu.freeFMUState(state)
    first = run(fmu, 300, 400)
    restored = fmu.deserializeFMUState(blob)
    fmu.setFMUState(restored)
    fmu.freeFMUState(restored)
    assert fmu.getFloat64([0]) == [0.3]
    again = run(fmu, 300, 400)
    other = _slave3(fused_loop3)
    restored = other.deserializeFMUState(blob)
    other.setFMUState(restored)
    other.freeFMUState(restored)
    fresh = run(other, 300, 400)
    assert np.array_equal(first, again) and np.array_equal(first, fresh) and np.ptp(first) > 0
    assert other.getFloat64([vr["plant.q[8]"]]) == [master_gs.get("plant.q[8]")[400]]
    # fmi3Reset starts the composite and every component over: the same 0.4 s again
    fmu.reset()
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    assert np.array_equal(run(fmu, 0, 400)[300:], first)
    for f in (fmu, other):
        f.terminate()
        f.freeInstance()


def test_fmi3_fused_fmu_wrong_calls_give_fmi3error_with_a_message(fused_loop3):
    md = read_model_description(str(fused_loop3))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    n_vr = 1 + max(vr.values())

    def fresh(start=True):
        log = _Log()
        return _slave3(fused_loop3, log, start), log

    f, log = fresh()
    assert _status(f.getFloat64, [n_vr + 5]) == 3
    assert f"fmi3GetFloat64: unknown value reference {n_vr + 5}" in log.text()
    f, log = fresh()
    assert _status(f.getFloat64, [vr["plant.q[8]"], vr["plant.q[9]"]], 3) == 3
    assert "fmi3GetFloat64: nValues = 3, but the 2 value references have 2 values" in log.text()
    f, log = fresh()
    assert _status(f.setFloat64, [vr["disturbance.t_start[1]"]] * 2, [0.1]) == 3
    assert "fmi3SetFloat64: nValues = 1, but the 2 value references have 2 values" in log.text()
    f, log = fresh()
    assert _status(f.getFloat64, [vr["sensors.velocity_filter"]]) == 3
    assert "sensors.velocity_filter (vr " in log.text() and \
        "is a Boolean variable, not Float64" in log.text()
    f, log = fresh()
    assert _status(f.setFloat64, [vr["plant.q[1]"]], [0.5]) == 3
    assert "fmi3SetFloat64: plant.q[1] (vr 1) is a state and cannot be set" in log.text()
    f, log = fresh()
    assert _status(f.doStep, 0.0, 0.0015) == 3
    assert "communication step 0.0015 s is not a multiple of the fused step Ts" in log.text()
    assert _status(f.doStep, 0.0, 0.001) == 3  # the instance is in the error state now
    assert "must not be called in state error" in log.text()
    # a component's step that the fused step is no multiple of: refused at initialization
    f, log = fresh(start=False)
    f.enterInitializationMode(startTime=0.0)
    f.setFloat64([vr["swingup.Ts"]], [0.003])
    assert _status(f.exitInitializationMode) == 3
    assert "the fused step Ts = 0.001 s is not a multiple of swingup.Ts = 0.003 s" in log.text()


def test_cli_writes_the_fmi3_fused_fmu(tmp_path, capsys):
    from cosim.cli import main

    out = tmp_path / "sensing.fmu"
    assert main(["export", SCENARIO, "--fmu", str(out), "--only", "sensors", "--fmi", "3"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    md = read_model_description(str(out))
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == "sensing"
    assert sorted(read_model(out).inputs) == sorted(f"sensors.{b}[{i}]" for b in ("q", "qd")
                                                    for i in range(1, 10))


def test_bad_fmi_version_and_a_stale_runtime_are_refused(resolved, tmp_path, monkeypatch):
    import shutil

    from cosim.export import ExportError
    from cosim.export import fused

    with pytest.raises(ExportError, match="FMI version 4 is not supported; use one of 2, 3"):
        fused.build_fused(resolved, tmp_path / "x.fmu", fmi_version=4)
    # fmi3.c comes from the checkout: components built with another core are refused
    runtime = tmp_path / "runtime"
    shutil.copytree(fused.RUNTIME_DIR, runtime)
    (runtime / "runtime.h").write_text((runtime / "runtime.h").read_text() + "/* changed */\n")
    monkeypatch.setattr(fused, "RUNTIME_DIR", runtime)
    with pytest.raises(ExportError, match=r"SphericalPendulumRobot.fmu was built with another "
                       r"runtime than this checkout's \(runtime.h differs\), and the FMI 3 API layer.*`cosim build`"):
        fused.build_fused(resolved, tmp_path / "x.fmu", fmi_version=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runtime"]  # nothing written


def test_cli_fmi_version_and_ssp_with_fmi3_are_clear_errors(tmp_path, capsys):
    from cosim.cli import main

    for bad in ("4", "2.0", "three"):
        with pytest.raises(SystemExit) as e:
            main(["export", SCENARIO, "--fmu", str(tmp_path / "x.fmu"), "--fmi", bad])
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert "argument --fmi: invalid" in err and bad in err
    out = tmp_path / "x.ssp"
    assert main(["export", SCENARIO, "--ssp", str(out), "--fmi", "3", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "SSP 1.0" in err and "FMI 2.0 FMUs" in err and "--fmu OUT.fmu --fmi 3" in err
    assert list(tmp_path.iterdir()) == []


def test_fmi3_fused_loop_equals_the_master_on_the_fmi3_fmus(fused_loop3, master_gs, tmp_path,
                                                            capsys):
    """The master on the separate FMI 3.0 FMUs (build/fmus3, which tests/fmi3 builds too) over
    the whole 10 s, and the CLI's message when the components given are FMI 3.0 builds."""
    from cosim.cli import main
    from cosim.scenario import load_scenario
    from fmu_catalog.build import build_all

    from .conftest import MODELS

    fmus3 = ROOT / "build" / "fmus3"
    build_all(fmus3, names=MODELS, fmi_version=3)
    s = load_scenario(SCENARIO)
    sep3 = simulate(resolve(s, fmu_dir=fmus3))
    loop = simulate(resolve(_alone(s, fused_loop3)))
    for n in master_gs.names:
        np.testing.assert_array_equal(sep3.get(n), master_gs.get(n), err_msg=n)
        np.testing.assert_array_equal(loop.get("loop." + n), sep3.get(n), err_msg=n)
    out = tmp_path / "x.fmu"
    assert main(["export", SCENARIO, "--fmu", str(out), "--fmi", "3", "--fmu-dir", str(fmus3),
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "built from FMI 2.0 FMUs" in err and "--fmi 3 makes the fused FMU FMI 3.0" in err
    assert not out.exists()

