"""The generic FMI 2.0 runtime and the FMU builder, on a toy two-mass plant.

References are independent: a tight scipy solution of the same ODE written out by hand,
CasADi's own Function and jacobian of the definition, and exact (bit-for-bit) equality for
FMU-state round trips.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import zipfile
from ctypes import POINTER, byref, c_double, c_size_t, c_uint, c_void_p

import casadi as ca
import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi2 import fmi2Error, fmi2OK
from toy_models import TOY_P, reference, two_mass_chain

from fmu_build.fmu import BuildError, _base_unit, build_fmu, derivative_unit
from fmu_build.validate import LogCapture, open_instance, status_of, validate_fmu

DP = POINTER(c_double)


def vrs(md) -> dict[str, int]:
    return {v.name: v.valueReference for v in md.modelVariables}


def started(toy_dir, md, kind, log=None, params=None, **kw):
    log = log or LogCapture()
    fmu = open_instance(toy_dir, md, kind, log, **kw)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    if params:
        v = vrs(md)
        fmu.setReal([v[n] for n in params], list(params.values()))
    fmu.exitInitializationMode()
    if kind == "ME":
        from fmpy.fmi2 import fmi2EventInfo

        fmu.fmi2NewDiscreteStates(fmu.component, byref(fmi2EventInfo()))
        fmu.enterContinuousTimeMode()
    return fmu, log


def free(fmu):
    fmu.fmi2FreeInstance(fmu.component)


def arr(x):
    return np.ascontiguousarray(x, dtype=float)


# ------------------------------------------------------------------ model description


def test_validate_fmu_reports_nothing(toy_fmu):
    assert validate_fmu(toy_fmu) == []


def test_model_description_declares_what_the_runtime_does(toy_md, toy_fmu):
    v = vrs(toy_md)
    assert toy_md.guid.startswith("{") and len(toy_md.guid) == 38
    for iface in (toy_md.modelExchange, toy_md.coSimulation):
        assert iface.modelIdentifier == "toy_chain"
        assert iface.providesDirectionalDerivative and iface.canGetAndSetFMUstate
        assert iface.canSerializeFMUstate
    assert toy_md.coSimulation.canHandleVariableCommunicationStepSize
    assert toy_md.defaultExperiment.stepSize == "0.001"
    assert [c.name for c in toy_md.logCategories][:1] == ["logEvents"]
    # a[2] depends directly on the force F; f_spring does not (no feedthrough)
    deps = {o.variable.name: {d.name for d in o.dependencies} for o in toy_md.outputs}
    assert deps["a[2]"] == {"x[1]", "x[2]", "v[1]", "v[2]", "F"}
    assert deps["f_spring"] == {"x[1]", "x[2]"}
    assert deps["x[1]"] == {"x[1]"}
    ders = {d.variable.name: {x.name for x in d.dependencies} for d in toy_md.derivatives}
    assert ders["der(x[1])"] == {"v[1]"}
    h = next(x for x in toy_md.modelVariables if x.name == "h_int")
    assert (h.causality, h.start, h.unit) == ("parameter", "0.0001", "s")
    assert v["time"] == 0
    with zipfile.ZipFile(toy_fmu) as zf:
        names = set(zf.namelist())
    assert {"sources/fmi2.c", "sources/runtime.c", "sources/model.c", "sources/CMakeLists.txt",
            "sources/fmi2Functions.h", "binaries/linux64/toy_chain.so"} <= names


def test_units():
    assert _base_unit("N.s/m") == ({"kg": 1, "s": -1}, 1.0)
    assert _base_unit("kg.m2") == ({"kg": 1, "m": 2}, 1.0)
    exps, f = _base_unit("deg/s")
    assert exps == {"rad": 1, "s": -1} and f == pytest.approx(math.pi / 180)
    assert _base_unit("furlong") is None
    assert [derivative_unit(u) for u in ("rad", "rad/s", "m/s2", "")] == [
        "rad/s", "rad/s2", "m/s3", "1/s"]


# ------------------------------------------------------------------ build


def test_rebuild_only_when_sources_change(tmp_path):
    defn = two_mass_chain("toy_rebuild")
    fmu = build_fmu(defn, tmp_path)
    stamp = json.loads((tmp_path / "toy_rebuild.fmu.stamp").read_text())
    mtime = fmu.stat().st_mtime_ns
    assert build_fmu(defn, tmp_path) == fmu and fmu.stat().st_mtime_ns == mtime
    changed = two_mass_chain("toy_rebuild")
    changed.parameters[0] = type(changed.parameters[0])("m[1]", "kg", "Mass 1", start=2.0)
    build_fmu(changed, tmp_path)
    stamp2 = json.loads((tmp_path / "toy_rebuild.fmu.stamp").read_text())
    assert stamp2["guid"] != stamp["guid"] and fmu.stat().st_mtime_ns != mtime
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_failed_compile_raises_with_stderr_and_leaves_no_fmu(tmp_path):
    with pytest.raises(BuildError, match="compiling .* failed") as e:
        build_fmu(two_mass_chain("toy_bad"), tmp_path, opt_level="-Obogus")
    assert "-O" in str(e.value)  # gcc's own message
    assert list(tmp_path.iterdir()) == []


def test_sources_rebuild_to_a_working_binary(toy_dir, toy_md, tmp_path):
    src = os.path.join(toy_dir, "sources")
    files = [os.path.join(src, f) for f in toy_md.buildConfigurations[0].sourceFileSets[0].sourceFiles]
    so = tmp_path / "rebuilt.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O1", "-I", src, *files, "-o", str(so), "-lm"],
                   check=True, capture_output=True)
    from fmpy.fmi2 import FMU2Slave

    fmu = FMU2Slave(guid=toy_md.guid, unzipDirectory=toy_dir, modelIdentifier="toy_chain",
                    libraryPath=str(so))
    fmu.instantiate(callbacks=LogCapture().callbacks)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 1e-3)
    assert fmu.getReal([vrs(toy_md)["time"]]) == [1e-3]
    free(fmu)


# ------------------------------------------------------------------ numbers


def test_simulate_fmu_me_and_cs_match_reference(toy_fmu):
    t = np.linspace(0.0, 2.0, 2001)
    ref = reference(TOY_P, 0.0, 2.0, t)
    me = simulate_fmu(str(toy_fmu), fmi_type="ModelExchange", stop_time=2.0,
                      relative_tolerance=1e-10, output_interval=1e-3, output=["x[1]", "x[2]"])
    cs = simulate_fmu(str(toy_fmu), fmi_type="CoSimulation", stop_time=2.0,
                      output_interval=1e-3, output=["x[1]", "x[2]"])
    for res in (me, cs):
        assert res["time"][-1] == pytest.approx(2.0)
        got = np.column_stack([np.interp(t, res["time"], res[n]) for n in ("x[1]", "x[2]")])
        assert np.max(np.abs(got - ref[:, :2])) < 1e-6
    assert np.max(np.abs(ref[:, 1])) > 0.02  # the motion is not trivially small


def test_cs_over_2s_matches_tight_reference(toy_dir, toy_md):
    force = 0.5
    v = vrs(toy_md)
    fmu, _ = started(toy_dir, toy_md, "CS")
    fmu.setReal([v["F"]], [force])
    xs = [v[n] for n in ("x[1]", "x[2]", "v[1]", "v[2]")]
    rows = []
    for k in range(2000):
        fmu.doStep(k * 1e-3, 1e-3)
        rows.append(fmu.getReal(xs))
    assert fmu.getReal([v["time"]])[0] == pytest.approx(2.0, abs=1e-12)
    free(fmu)
    t = np.arange(1, 2001) * 1e-3
    ref = reference(TOY_P, force, 2.0, t)
    err = np.max(np.abs(np.array(rows) - ref), axis=0)
    assert np.all(err < 1e-6), err
    # outputs after DoStep reflect the state at the end of the step: f_spring = k2 (x2 - x1)
    assert rows[-1][1] - rows[-1][0] == pytest.approx(ref[-1, 1] - ref[-1, 0], abs=1e-9)


def test_cs_substeps_hit_the_step_exactly(toy_dir, toy_md):
    """1 ms with h_int = 1e-4 and 0.25 ms + 0.75 ms give the same state (10 equal substeps
    vs 3 + 8 substeps would not); the FMU time is the sum of the steps."""
    v = vrs(toy_md)
    a, _ = started(toy_dir, toy_md, "CS", params={"h_int": 1e-3})
    b, _ = started(toy_dir, toy_md, "CS", params={"h_int": 1e-3})
    a.doStep(0.0, 1e-3)
    b.doStep(0.0, 4e-4)
    b.doStep(4e-4, 6e-4)
    assert b.getReal([v["time"]])[0] == 1e-3
    xa, xb = a.getReal([v["x[1]"]])[0], b.getReal([v["x[1]"]])[0]
    assert xa != xb and xa == pytest.approx(xb, rel=1e-9)
    free(a)
    free(b)


def _casadi(defn):
    f = ca.Function("f", [defn.x, defn.u, defn.p], [defn.xdot, defn.y])
    jac = ca.Function("j", [defn.x, defn.u, defn.p],
                      [ca.jacobian(defn.xdot, ca.vertcat(defn.x, defn.u)),
                       ca.jacobian(defn.y, ca.vertcat(defn.x, defn.u))])
    return f, jac


def test_derivatives_and_outputs_equal_casadi_at_random_states(toy_dir, toy_md, toy_defn):
    f, _ = _casadi(toy_defn)
    v = vrs(toy_md)
    y_vr = [v["a[2]"], v["f_spring"]]
    fmu, _ = started(toy_dir, toy_md, "ME")
    rng = np.random.default_rng(1)
    dx = np.zeros(4)
    for _ in range(100):
        x = arr(rng.normal(size=4))
        u = rng.normal()
        fmu.setContinuousStates(x.ctypes.data_as(DP), 4)
        fmu.setReal([v["F"]], [u])
        fmu.getDerivatives(dx.ctypes.data_as(DP), 4)
        xdot, y = (np.array(a).ravel() for a in f(x, u, TOY_P))
        np.testing.assert_allclose(dx, xdot, rtol=1e-12, atol=1e-300)
        np.testing.assert_allclose(fmu.getReal(y_vr), y, rtol=1e-12)
    free(fmu)


def test_directional_derivatives_equal_casadi_jacobian(toy_dir, toy_md, toy_defn):
    _, jac = _casadi(toy_defn)
    v = vrs(toy_md)
    knowns = [v[n] for n in ("x[1]", "x[2]", "v[1]", "v[2]", "F")]
    unknowns = [v[n] for n in ("der(x[1])", "der(x[2])", "der(v[1])", "der(v[2])",
                               "a[2]", "f_spring", "x[1]")]
    fmu, _ = started(toy_dir, toy_md, "ME")
    rng = np.random.default_rng(2)
    for _ in range(20):
        x = arr(rng.normal(size=4))
        u = rng.normal()
        fmu.setContinuousStates(x.ctypes.data_as(DP), 4)
        fmu.setReal([v["F"]], [u])
        jx, jy = (np.array(a) for a in jac(x, u, TOY_P))
        expect = np.vstack([jx, jy, np.eye(5)[0]])
        for j, known in enumerate(knowns):
            col = fmu.getDirectionalDerivative(unknowns, [known], [1.0])
            np.testing.assert_allclose(col, expect[:, j], rtol=1e-10, atol=1e-12)
        seed = rng.normal(size=5)  # several knowns at once: J @ seed
        got = fmu.getDirectionalDerivative(unknowns, knowns, list(seed))
        np.testing.assert_allclose(got, expect @ seed, rtol=1e-10, atol=1e-12)
    free(fmu)
    cs, _ = started(toy_dir, toy_md, "CS")  # CS: d output / d input
    assert cs.getDirectionalDerivative([v["a[2]"]], [v["F"]], [1.0])[0] == pytest.approx(
        1 / TOY_P[1], rel=1e-14)
    free(cs)


# ------------------------------------------------------------------ FMU state


def _run_cs(fmu, v, t0, n):
    out = []
    for k in range(n):
        t = t0 + k * 1e-3
        fmu.setReal([v["F"]], [math.sin(7 * t)])
        fmu.doStep(t, 1e-3)
        out.append(fmu.getReal([v["x[1]"], v["x[2]"], v["v[1]"], v["v[2]"], v["a[2]"]]))
    return np.array(out)


def test_fmu_state_roundtrip_is_bit_exact(toy_dir, toy_md):
    v = vrs(toy_md)
    fmu, _ = started(toy_dir, toy_md, "CS")
    _run_cs(fmu, v, 0.0, 100)
    state = fmu.getFMUstate()
    first = _run_cs(fmu, v, 0.1, 300)
    fmu.setFMUstate(state)
    second = _run_cs(fmu, v, 0.1, 300)
    assert np.array_equal(first, second)
    # serialize, then restore into a different instance
    blob = fmu.serializeFMUstate(state)
    fmu.freeFMUstate(state)
    other, _ = started(toy_dir, toy_md, "CS", name="other")
    restored = other.deSerializeFMUstate(blob)
    other.setFMUstate(restored)
    third = _run_cs(other, v, 0.1, 300)
    assert np.array_equal(first, third)
    other.freeFMUstate(restored)
    free(other)
    free(fmu)


def test_me_state_roundtrip(toy_dir, toy_md):
    fmu, _ = started(toy_dir, toy_md, "ME")
    x = arr([0.1, 0.2, 0.3, 0.4])
    fmu.setContinuousStates(x.ctypes.data_as(DP), 4)
    fmu.setTime(0.5)
    state = fmu.getFMUstate()
    fmu.setContinuousStates(arr([9, 9, 9, 9]).ctypes.data_as(DP), 4)
    fmu.setFMUstate(state)
    got = np.zeros(4)
    fmu.getContinuousStates(got.ctypes.data_as(DP), 4)
    assert np.array_equal(got, x) and fmu.getReal([0]) == [0.5]
    fmu.freeFMUstate(state)
    free(fmu)


def test_deserialize_rejects_wrong_size_and_magic(toy_dir, toy_md):
    fmu, log = started(toy_dir, toy_md, "CS")
    blob = fmu.serializeFMUstate(fmu.getFMUstate())
    assert status_of(fmu.deSerializeFMUstate, blob[:-8]) == fmi2Error
    assert "bytes, expected" in log.text()
    fmu.reset()
    log.clear()
    assert status_of(fmu.deSerializeFMUstate, b"X" + blob[1:]) == fmi2Error
    assert "magic" in log.text()
    free(fmu)


# ------------------------------------------------------------------ memory and instances


def _rss_pages() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1])


def test_1000_instantiate_free_cycles_do_not_grow_memory(toy_dir, toy_md):
    from fmpy.fmi2 import FMU2Slave

    log = LogCapture()
    fmu = FMU2Slave(guid=toy_md.guid, unzipDirectory=toy_dir, modelIdentifier="toy_chain")

    def cycle():
        fmu.instantiate(callbacks=log.callbacks)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 1e-3)
        s = fmu.getFMUstate()
        fmu.freeFMUstate(s)
        fmu.fmi2FreeInstance(fmu.component)

    for _ in range(100):
        cycle()
    before = _rss_pages()
    for _ in range(1000):
        cycle()
    grown_kb = (_rss_pages() - before) * os.sysconf("SC_PAGE_SIZE") / 1024
    assert grown_kb < 256, grown_kb  # one leaked instance per cycle would be > 1 MB
    assert log.messages == []


def test_two_instances_are_independent(toy_dir, toy_md):
    v = vrs(toy_md)
    a, _ = started(toy_dir, toy_md, "CS", name="a")
    b, _ = started(toy_dir, toy_md, "CS", name="b", params={"m[1]": 3.0})
    ra, rb = [], []
    for k in range(50):  # interleaved
        ra.append(_run_cs(a, v, k * 1e-3, 1)[0])
        rb.append(_run_cs(b, v, k * 1e-3, 1)[0])
    free(b)
    alone, _ = started(toy_dir, toy_md, "CS", name="alone")
    assert np.array_equal(np.array(ra), _run_cs(alone, v, 0.0, 50))
    assert not np.array_equal(np.array(ra), np.array(rb))
    free(alone)
    free(a)


# ------------------------------------------------------------------ bad use


def test_do_step_before_initialization(toy_dir, toy_md):
    log = LogCapture()
    fmu = open_instance(toy_dir, toy_md, "CS", log)
    assert status_of(fmu.doStep, 0.0, 1e-3) == fmi2Error
    assert "fmi2DoStep must not be called in state instantiated" in log.text()
    # the instance is now in the error state until reset
    assert status_of(fmu.setupExperiment) == fmi2Error
    assert "in state error" in log.text()
    assert fmu.reset() == fmi2OK
    assert fmu.setupExperiment(startTime=0.0) == fmi2OK
    free(fmu)


def test_unknown_value_reference(toy_dir, toy_md):
    fmu, log = started(toy_dir, toy_md, "CS")
    assert status_of(fmu.getReal, [999]) == fmi2Error
    assert "unknown value reference 999" in log.text()
    log.clear()
    # value references are unique across types (the variable table): a Real asked as another
    # type is refused, naming the function, the variable and its type
    assert status_of(fmu.getInteger, [0]) == fmi2Error
    assert "fmi2GetInteger: time (vr 0) is a Real variable, not Integer" in log.text()
    free(fmu)
    fmu, log = started(toy_dir, toy_md, "CS")
    assert status_of(fmu.getBoolean, [999]) == fmi2Error
    assert "fmi2GetBoolean: unknown value reference 999" in log.text()
    free(fmu)


def test_nan_and_inf_inputs_are_rejected_and_change_nothing(toy_dir, toy_md):
    v = vrs(toy_md)
    fmu, log = started(toy_dir, toy_md, "CS")
    fmu.setReal([v["F"]], [1.0])
    assert status_of(fmu.setReal, [v["F"], v["F"]], [2.0, float("nan")]) == fmi2Error
    assert "fmi2SetReal: F = nan (vr 9) is not finite" in log.text()
    assert fmu.getReal([v["F"]]) == [1.0]  # first value of the rejected call not applied
    fmu.reset()
    log.clear()
    assert status_of(fmu.setReal, [v["k[2]"]], [float("inf")]) == fmi2Error
    assert "k[2] = inf" in log.text()
    free(fmu)


def test_negative_mass_fails_at_exit_initialization(toy_dir, toy_md):
    v = vrs(toy_md)
    log = LogCapture()
    fmu = open_instance(toy_dir, toy_md, "CS", log)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([v["m[1]"]], [-2.5])
    assert status_of(fmu.exitInitializationMode) == fmi2Error
    assert "mass m[1] must be positive (value = -2.5)" in log.text()
    free(fmu)


@pytest.mark.parametrize("h", [0.0, -1e-3, 1e-12, 1e-300])
def test_step_parameter_out_of_range_is_refused_where_it_is_set(toy_dir, toy_md, h):
    """h_int below RT_MIN_STEP = 1e-9 s (or not positive) is refused by fmi2SetReal and the
    rejected call changes nothing: the default 1e-4 s still integrates."""
    v = vrs(toy_md)
    log = LogCapture()
    fmu = open_instance(toy_dir, toy_md, "CS", log)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    assert status_of(fmu.setReal, [v["h_int"]], [h]) == fmi2Error
    assert f"h_int must be positive and finite, at least 1e-09 s (value = {h:g})" in log.text()
    fmu.reset()
    fmu.enterInitializationMode()
    fmu.setReal([v["h_int"]], [1e-9])  # the smallest allowed step is accepted
    fmu.setReal([v["h_int"]], [1e-4])
    fmu.exitInitializationMode()
    assert fmu.getReal([v["h_int"]]) == [1e-4]
    free(fmu)


def test_null_pointers(toy_dir, toy_md):
    fmu, log = started(toy_dir, toy_md, "CS")
    vr = (c_uint * 1)(1)
    assert fmu.dll.fmi2GetReal(fmu.component, vr, 1, None) == fmi2Error
    assert "fmi2GetReal: argument value must not be NULL" in log.text()
    fmu.reset()
    log.clear()
    fmu.dll.fmi2SetReal.argtypes = [c_void_p, c_void_p, c_uint, c_void_p]
    assert fmu.dll.fmi2SetReal(fmu.component, None, 1, None) == fmi2Error
    assert "argument vr must not be NULL" in log.text()
    assert fmu.dll.fmi2DoStep(None, c_double(0.0), c_double(1e-3), 1) == fmi2Error
    assert fmu.dll.fmi2GetFMUstate(fmu.component, None) == fmi2Error
    free(fmu)
    assert fmu.dll.fmi2Instantiate(b"x", 1, toy_md.guid.encode(), b"", None, 0, 0) is None


def test_more_bad_use(toy_dir, toy_md):
    v = vrs(toy_md)
    fmu, log = started(toy_dir, toy_md, "CS")
    cases = [
        (lambda: fmu.setReal([v["m[1]"]], [2.0]),
         "parameter m[1] (vr 12) is fixed and cannot be set in stepComplete"),
        (lambda: fmu.setReal([v["a[2]"]], [2.0]), "a[2] (vr 10) is an output and cannot be set"),
        (lambda: fmu.doStep(0.0, -1e-3), "communicationStepSize = -0.001 must be positive"),
        (lambda: fmu.doStep(0.5, 1e-3), "currentCommunicationPoint = 0.5 differs"),
        (lambda: fmu.dll.fmi2GetDerivatives(c_void_p(fmu.component), None, c_size_t(4)),
         "only for Model Exchange, but the instance is Co-Simulation"),
        (lambda: fmu.getDirectionalDerivative([v["a[2]"]], [v["m[1]"]], [1.0]),
         "known m[1] (vr 12) must be a state or an input"),
        (lambda: fmu.setDebugLogging(True, ["logNothing"]), "unknown log category 'logNothing'"),
    ]
    for call, message in cases:
        fmu.reset()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        log.clear()
        assert status_of(call) == fmi2Error, message
        assert message in log.text(), (message, log.text())
    free(fmu)
    log = LogCapture()
    me = open_instance(toy_dir, toy_md, "ME", log)
    x = np.zeros(4)
    assert status_of(me.getContinuousStates, x.ctypes.data_as(DP), 3) == fmi2Error
    assert "fmi2GetContinuousStates must not be called in state instantiated" in log.text()
    free(me)


def test_wrong_guid_and_logging_switches(toy_dir, toy_md):
    from fmpy.fmi2 import FMU2Slave

    log = LogCapture()
    bad = FMU2Slave(guid="{nope}", unzipDirectory=toy_dir, modelIdentifier="toy_chain")
    with pytest.raises(Exception, match="Failed to instantiate"):
        bad.instantiate(callbacks=log.callbacks)
    assert "GUID {nope} does not match" in log.text()

    fmu, log = started(toy_dir, toy_md, "CS", logging_on=True)
    assert any(cat == "logEvents" and "initializationMode -> stepComplete" in m
               for _, cat, m in log.messages)
    fmu.setDebugLogging(False, [])  # everything off, errors included
    log.clear()
    assert status_of(fmu.getReal, [999]) == fmi2Error
    assert log.messages == []
    fmu.reset()
    fmu.setDebugLogging(True, ["logStatusError"])
    assert status_of(fmu.getReal, [999]) == fmi2Error
    assert [(s, c) for s, c, _ in log.messages] == [(fmi2Error, "logStatusError")]
    free(fmu)


def test_validate_reports_non_fmus_instead_of_raising(tmp_path, toy_fmu):
    import zipfile

    from fmu_build.validate import validate_fmu

    text = tmp_path / "text.fmu"
    text.write_text("hello")
    assert validate_fmu(text) == ["not an FMU: the file is not a zip archive"]
    stripped = tmp_path / "nobinary.fmu"
    with zipfile.ZipFile(toy_fmu) as src, zipfile.ZipFile(stripped, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    problems = validate_fmu(stripped)
    assert problems and all("shared library" in p for p in problems)  # one line per interface


# ------------------------------------------------------------------ non-finite results (issue 14)


def test_me_non_finite_derivative_is_discard_and_the_instance_stays_usable(toy_dir, toy_md, toy_defn):
    """Model Exchange: a state where k3 x^3 overflows gives fmi2Discard (the standard's
    "function outside its domain: retry with a smaller step"), not NaN with fmi2OK; the next
    state evaluates normally and equals CasADi."""
    from fmpy.fmi2 import fmi2Discard

    f, _ = _casadi(toy_defn)
    fmu, log = started(toy_dir, toy_md, "ME")
    dx = np.zeros(4)
    fmu.setContinuousStates(arr([1e200, 0.0, 0.0, 0.0]).ctypes.data_as(DP), 4)
    assert status_of(fmu.getDerivatives, dx.ctypes.data_as(DP), 4) == fmi2Discard
    assert "der(v[1]) is not finite (value = -inf)" in log.text()
    x = arr([0.1, -0.2, 0.3, 0.0])
    fmu.setContinuousStates(x.ctypes.data_as(DP), 4)
    fmu.getDerivatives(dx.ctypes.data_as(DP), 4)
    np.testing.assert_allclose(dx, np.array(f(x, 0.0, TOY_P)[0]).ravel(), rtol=1e-12, atol=1e-300)
    free(fmu)


def test_cs_non_finite_output_is_an_error_and_a_failed_step_is_rolled_back(toy_dir, toy_md):
    """Co-Simulation: F = DBL_MAX makes a[2] = (F - f12) / m[2] overflow (m[2] = 0.7 < 1).
    fmi2GetReal answers fmi2Error naming a[2]; the step whose state overflows fails and leaves
    time and state of the last good step, which fmi2LastSuccessfulTime reports."""
    import sys

    from fmpy.fmi2 import fmi2LastSuccessfulTime

    v = vrs(toy_md)
    xs = [v["time"], v["x[1]"], v["x[2]"], v["v[1]"], v["v[2]"]]
    for check_output in (True, False):
        fmu, log = started(toy_dir, toy_md, "CS")
        for k in range(3):
            fmu.doStep(k * 1e-3, 1e-3)
        good = fmu.getReal(xs)
        fmu.setReal([v["F"]], [sys.float_info.max])
        if check_output:
            assert status_of(fmu.getReal, [v["a[2]"]]) == fmi2Error
            assert "a[2] is not finite (value = inf)" in log.text()
        else:
            assert status_of(fmu.doStep, 3e-3, 1e-3) == fmi2Error
            assert "became non-finite" in log.text()
            assert fmu.getRealStatus(fmi2LastSuccessfulTime) == good[0] == 3e-3
            assert fmu.getReal(xs) == good  # bit for bit the state before the failed step
        free(fmu)
