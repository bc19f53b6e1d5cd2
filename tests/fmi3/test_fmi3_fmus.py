"""The FMI 3.0 FMUs (fmu_build/runtime/fmi3.c over the same core as fmi2.c) against fmpy and
against the FMI 2.0 FMUs of the same definitions: validation, equal results (same inputs,
same steps), directional derivatives, FMU state serialization, bad calls."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3LogMessageCallback
from fmpy.validation import validate_fmu

from .conftest import SLOW_PLANTS

PLANTS = ["SphericalPendulumRobot", "SphericalPendulumCartesian",
          *[pytest.param(n, marks=pytest.mark.slow) for n in SLOW_PLANTS]]
CONTROLLERS = ["Sensors", "CascadeStabilizer", "Supervisor", "Disturbance", "SwingUpLQR",
               "SwingUpLQRExperiment"]
STOP, STEP = 0.05, 1e-3
# fmpy's Model Exchange Euler steps at the output interval; at 1 ms it diverges on the stiff
# elastic plant (K = 15000 N m/rad) at 0.039 s in both versions: compare up to 0.03 s there
ME_STOP = {"SphericalPendulumRobotElastic": 0.03}


@functools.lru_cache(maxsize=None)
def _unzipped(path) -> str:
    return extract(str(path))


# on/off inputs: FMI 2 Booleans, served as Float64 0/1 by the FMI 3 FMUs for now
FLAG_INPUTS = ("enable", "finished")


def _inputs(md, stop: float = STOP) -> np.ndarray:
    """The same smooth input signal for both versions: start + 0.1 sin(2 pi (k+1) 7 t)."""
    ins = [v for v in md.modelVariables if v.causality == "input"]
    t = np.arange(0.0, stop + STEP / 2, STEP)
    sig = np.zeros(len(t), dtype=[("time", float)] + [(v.name, float) for v in ins])
    sig["time"] = t
    for k, v in enumerate(ins):
        if v.type not in ("Real", "Float64") or v.name in FLAG_INPUTS:  # a flag: off, then on
            sig[v.name] = (t >= stop / 2).astype(float)
            continue
        sig[v.name] = float(v.start or 0.0) + 0.1 * np.sin(2 * np.pi * (k + 1) * 7 * t)
    return sig


def _recorded(md) -> list[str]:
    return [v.name for v in md.modelVariables
            if v.causality == "output" or (v.causality == "local" and "der(" not in v.name)]


def _simulate(path, fmi_type: str, stop: float = STOP):
    d = _unzipped(path)
    md = read_model_description(d)
    kw = dict(solver="Euler", step_size=STEP) if fmi_type == "ModelExchange" else {}
    return simulate_fmu(d, fmi_type=fmi_type, stop_time=stop, output_interval=STEP,
                        input=_inputs(md, stop), output=_recorded(md), **kw)


def _compare(r3, r2, stop: float = STOP):
    # fmpy orders the columns by type (FMI 2 Booleans/Integers after the Reals): compare by name
    assert sorted(r3.dtype.names) == sorted(r2.dtype.names)
    assert len(r3) == len(r2) == round(stop / STEP) + 1
    for name in r2.dtype.names:
        np.testing.assert_allclose(r3[name].astype(float), r2[name].astype(float), rtol=1e-12, atol=1e-12,
                                   err_msg=name)


# ------------------------------------------------------------------ model description


@pytest.mark.parametrize("name", PLANTS + CONTROLLERS)
def test_fmpy_validates_the_fmi3_fmu_and_its_variables_equal_the_fmi2_ones(fmu3, fmu2, name):
    assert validate_fmu(str(fmu3(name))) == []
    # fmpy does not check sources/buildDescription.xml: its FMI 3 schema does
    import zipfile
    from pathlib import Path

    import fmpy
    from lxml import etree

    xsd = Path(fmpy.__file__).parent / "schema" / "fmi3" / "fmi3BuildDescription.xsd"
    build_xml = zipfile.ZipFile(fmu3(name)).read("sources/buildDescription.xml")
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    assert schema.validate(etree.fromstring(build_xml)), schema.error_log
    md3, md2 = read_model_description(str(fmu3(name))), read_model_description(str(fmu2(name)))
    assert (md3.fmiVersion, md2.fmiVersion) == ("3.0", "2.0")
    assert (md3.modelExchange is not None) == (md2.modelExchange is not None) == (name not in CONTROLLERS)
    assert md3.coSimulation is not None
    fields = ("name", "valueReference", "causality", "variability", "initial", "unit", "min",
              "max", "start", "description")
    rows3 = [tuple(getattr(v, f) for f in fields) for v in md3.modelVariables]

    def as_float64(v, f):  # FMI 3 serves the FMI 2 Booleans/Integers as Float64 for now
        x = getattr(v, f)
        if v.type == "Real" or x is None or f not in ("start", "min", "max"):
            return x
        return {"true": "1.0", "false": "0.0"}[x] if x in ("true", "false") else repr(float(x))

    rows2 = [tuple(as_float64(v, f) for f in fields) for v in md2.modelVariables]
    assert rows3 == rows2
    assert all(v.type == "Float64" for v in md3.modelVariables)
    # the derivative attribute names the same state (FMI 3 by value reference)
    der3 = {v.name: v.derivative.name for v in md3.modelVariables if v.derivative}
    der2 = {v.name: v.derivative.name for v in md2.modelVariables if v.derivative}
    assert der3 == der2 and (len(der3) > 0) == (name not in CONTROLLERS)
    # same dependency structure
    deps = lambda us: sorted((u.variable.name, tuple(sorted(d.name for d in (u.dependencies or []))))
                             for u in us)
    assert deps(md3.outputs) == deps(md2.outputs)
    assert deps(md3.derivatives) == deps(md2.derivatives)
    assert deps(md3.initialUnknowns) == deps(md2.initialUnknowns)


# ------------------------------------------------------------------ results equal FMI 2


@pytest.mark.parametrize("name", PLANTS)
@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_plant_results_equal_the_fmi2_fmu(fmu3, fmu2, name, fmi_type):
    stop = ME_STOP.get(name, STOP) if fmi_type == "ModelExchange" else STOP
    r3, r2 = _simulate(fmu3(name), fmi_type, stop), _simulate(fmu2(name), fmi_type, stop)
    _compare(r3, r2, stop)
    moved = max(np.ptp(r2[n]) for n in r2.dtype.names if n != "time")
    assert moved > 1e-6  # the comparison is not between two constant records


@pytest.mark.parametrize("name", CONTROLLERS)
def test_controller_results_equal_the_fmi2_fmu(fmu3, fmu2, name):
    _compare(_simulate(fmu3(name), "CoSimulation"), _simulate(fmu2(name), "CoSimulation"))


# ------------------------------------------------------------------ instances


class _Log:
    def __init__(self) -> None:
        self.messages: list[tuple[int, str, str]] = []

        def log(_env, status, category, message):
            self.messages.append((status, (category or b"").decode(), (message or b"").decode()))

        self.callback = log

    def text(self) -> str:
        return "\n".join(m for _, _, m in self.messages)


def _slave3(path, log: _Log | None = None, start=True) -> FMU3Slave:
    d = _unzipped(path)
    md = read_model_description(d)
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="probe3")
    fmu.instantiate(logMessage=log.callback if log else None)
    if start:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
    return fmu


def _slave2(path) -> FMU2Slave:
    d = _unzipped(path)
    md = read_model_description(d)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="probe2")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu


def _vrs(md, pred) -> list[int]:
    return [v.valueReference for v in md.modelVariables if pred(v)]


def _status(call, *args) -> int:
    try:
        call(*args)
    except FMICallException as e:
        return e.status
    return 0


def test_directional_derivatives_equal_the_fmi2_ones_and_finite_differences(fmu3, fmu2):
    path3, path2 = fmu3("SphericalPendulumRobot"), fmu2("SphericalPendulumRobot")
    md = read_model_description(str(path3))
    states = _vrs(md, lambda v: v.causality in ("output", "local") and v.initial == "calculated"
                  and "der(" not in v.name and v.variability == "continuous"
                  and any(w.derivative is v for w in md.modelVariables))
    ders = _vrs(md, lambda v: v.derivative is not None)
    ins = _vrs(md, lambda v: v.causality == "input")
    unknowns = ders + _vrs(md, lambda v: v.causality == "output" and v.valueReference not in states)
    f3, f2 = _slave3(path3), _slave2(path2)
    rng = np.random.default_rng(1)
    tau = list(rng.uniform(-3, 3, len(ins)))
    for f, set_ in ((f3, f3.setFloat64), (f2, f2.setReal)):
        set_(ins, tau)
        for k in range(20):
            f.doStep(k * STEP, STEP)
    knowns = states + ins
    jac3 = np.empty((len(unknowns), len(knowns)))
    for j, k in enumerate(knowns):  # seed by seed, as CVODE-type importers ask
        d3 = f3.getDirectionalDerivative(unknowns, [k], [1.0])
        d2 = f2.getDirectionalDerivative(unknowns, [k], [1.0])
        assert list(d3) == list(d2)  # bit for bit: the same core answers both
        jac3[:, j] = d3
    # an independent check of one column: central differences of der(x) in the input tau[1]
    h = 1e-6
    col = knowns.index(ins[0])
    x0 = f3.getFloat64(ins)
    vals = []
    for s in (+1, -1):
        u = list(x0); u[0] += s * h
        f3.setFloat64(ins, u)
        vals.append(np.array(f3.getFloat64(unknowns)))
    f3.setFloat64(ins, x0)
    np.testing.assert_allclose(jac3[:, col], (vals[0] - vals[1]) / (2 * h), rtol=1e-5, atol=1e-6)
    assert np.abs(jac3[:, col]).max() > 1e-3
    for f in (f3, f2):
        f.terminate(); f.freeInstance()


@pytest.mark.parametrize("name", ["SphericalPendulumRobot", "CascadeStabilizer"])
def test_fmu_state_serialization_round_trip_reproduces_the_continuation(fmu3, name):
    path = fmu3(name)
    md = read_model_description(str(path))
    ins = _vrs(md, lambda v: v.causality == "input")
    outs = _vrs(md, lambda v: v.causality == "output")
    fmu = _slave3(path)
    rng = np.random.default_rng(0)
    sig = [list(np.array([float(v.start or 0.0) for v in md.modelVariables if v.causality == "input"])
                + rng.uniform(-0.1, 0.1, len(ins))) for _ in range(60)]

    def run(k0, k1):
        out = []
        for k in range(k0, k1):
            fmu.setFloat64(ins, sig[k]); fmu.doStep(k * STEP, STEP)
            out.append(fmu.getFloat64(outs))
        return np.array(out)

    run(0, 30)
    state = fmu.getFMUState()
    blob = fmu.serializeFMUState(state)
    fmu.freeFMUState(state)
    first = run(30, 60)
    restored = fmu.deserializeFMUState(blob)
    fmu.setFMUState(restored)
    assert fmu.getFloat64([0]) == [pytest.approx(30 * STEP, abs=1e-15)]  # time came back
    again = run(30, 60)
    fmu.freeFMUState(restored)
    fmu.terminate(); fmu.freeInstance()
    assert np.array_equal(first, again) and np.ptp(first) > 0


# ------------------------------------------------------------------ bad calls


def test_bad_calls_return_fmi3error_with_a_log_message(fmu3):
    path = fmu3("SphericalPendulumRobot")
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    n_vr = len(md.modelVariables)

    log = _Log()
    f = _slave3(path, log)
    assert _status(f.setFloat64, [vr["q[1]"]], [0.5]) == 3
    assert "fmi3SetFloat64: q[1]" in log.text() and "cannot be set" in log.text()

    log = _Log(); f = _slave3(path, log)
    assert _status(f.setFloat64, [vr["tau[2]"]], [float("nan")]) == 3
    assert "tau[2] = nan" in log.text()

    log = _Log(); f = _slave3(path, log)
    assert _status(f.getFloat64, [n_vr + 5]) == 3
    assert f"unknown value reference {n_vr + 5}" in log.text()

    log = _Log(); f = _slave3(path, log)
    assert _status(f.doStep, 0.5, STEP) == 3  # the FMU is at t = 0
    assert "currentCommunicationPoint = 0.5 differs from the FMU time 0" in log.text()

    log = _Log(); f = _slave3(path, log)
    assert _status(f.doStep, 0.0, 2000.0) == 3  # more RK4 substeps than the cap
    assert log.messages and log.messages[-1][0] == 3
    assert _status(f.doStep, 0.0, STEP) == 3  # the instance is now in the error state
    assert "must not be called in state error" in log.text()

    log = _Log(); f = _slave3(path, log)
    assert _status(f.getFloat64, [vr["q[1]"]], 2) == 3  # nValues != nValueReferences
    assert "nValues = 2 must equal nValueReferences = 1" in log.text()

    log = _Log(); f = _slave3(path, log)
    assert _status(f.getBoolean, [vr["q[1]"]]) == 3
    assert "no variables of this type" in log.text()

    log = _Log(); f = _slave3(path, log, start=False)
    f.enterInitializationMode(startTime=0.0)
    f.setFloat64([vr["m[3]"]], [-1.0])
    assert _status(f.exitInitializationMode) == 3
    assert "m[3] must be positive" in log.text()

    log = _Log(); f = _slave3(path, log)
    assert _status(f.enterInitializationMode) == 3  # already in step mode
    assert "fmi3EnterInitializationMode must not be called in state stepMode" in log.text()


def test_refused_instantiations_log_why(fmu3):
    path = fmu3("Sensors")
    d = _unzipped(path)
    md = read_model_description(d)
    log = _Log()
    me = FMU3Model(guid=md.guid, unzipDirectory=d, modelIdentifier="Sensors", instanceName="x")
    with pytest.raises(Exception, match="Failed to instantiate"):
        me.instantiate(logMessage=log.callback)
    assert "supports only Co-Simulation" in log.text()
    cs = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="Sensors", instanceName="x")
    with pytest.raises(Exception, match="Failed to instantiate"):
        cs.instantiate(logMessage=log.callback, eventModeUsed=True)
    assert "eventModeUsed must be false" in log.text()
    bad = FMU3Slave(guid="{not-the-token}", unzipDirectory=d, modelIdentifier="Sensors",
                    instanceName="x")
    with pytest.raises(Exception, match="Failed to instantiate"):
        bad.instantiate(logMessage=log.callback)
    assert "instantiationToken {not-the-token} does not match" in log.text()


# ------------------------------------------------------------------ cosim build --fmi 3


def test_cosim_build_fmi3_builds_fmi3_and_the_stamp_holds_the_version(tmp_path, capsys):
    import json

    from cosim.cli import _parser
    from cosim.commands import build

    # building all ten takes about a minute: the option is checked on the parser, the build
    # with one FMU through commands.build (what `cosim build` calls)
    assert _parser().parse_args(["build"]).fmi_version == 2
    assert _parser().parse_args(["build", "--fmi", "3"]).fmi_version == 3
    with pytest.raises(SystemExit):
        _parser().parse_args(["build", "--fmi", "4"])
    assert build(None, fmi_version=3, source="modelica") == 2
    assert "--from modelica builds FMI 2.0 FMUs only" in capsys.readouterr().err
    out = tmp_path / "fmus3"

    assert build(str(out), fmi_version=3, names=["Sensors"], quiet=True) == 0
    assert read_model_description(str(out / "Sensors.fmu")).fmiVersion == "3.0"
    stamp = json.loads((out / "Sensors.fmu.stamp").read_text())
    assert stamp["fmi_version"] == "3.0" and stamp["inputs"]["FMI version"] == "3.0"
    # the same folder asked for FMI 2: the version is an input, so the FMU is rebuilt as 2.0
    assert build(str(out), fmi_version=2, names=["Sensors"]) == 0
    assert "rebuilt (FMI version, " in capsys.readouterr().out
    assert read_model_description(str(out / "Sensors.fmu")).fmiVersion == "2.0"
