"""The FMI 3.0 FMUs (fmu_build/runtime/fmi3.c over the same core as fmi2.c) against fmpy and
against the FMI 2.0 FMUs of the same definitions: validation, equal results (same inputs,
same steps), directional derivatives, FMU state serialization, bad calls."""

from __future__ import annotations

import ctypes
import functools

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3LogMessageCallback
from fmpy.validation import validate_fmu

from cosim.resolve import element_names

from .conftest import SLOW_PLANTS

PLANTS = ["SphericalPendulumRobot", "SphericalPendulumCartesian",
          *[pytest.param(n, marks=pytest.mark.slow) for n in SLOW_PLANTS]]
CONTROLLERS = ["Sensors", "CascadeStabilizer", "Supervisor", "Disturbance", "SwingUpLQR",
               "SwingUpLQRExperiment"]
STOP, STEP = 0.05, 1e-3
# explicit Euler at 1 ms diverges on the stiff elastic plant (K = 15000 N m/rad) at about
# 0.039 s in both versions: compare up to 0.03 s there
ME_STOP = {"SphericalPendulumRobotElastic": 0.03}


@functools.lru_cache(maxsize=None)
def _unzipped(path) -> str:
    return extract(str(path))


def _scalars(md) -> list[tuple[str, object, int]]:
    """(scalar name, variable, element index) of every scalar: FMI 3 array elements row-major
    under the structured names the FMI 2 FMU uses (q -> q[1] .. q[9])."""
    return [(n, v, i) for v in md.modelVariables
            for i, n in enumerate(element_names(v.name, getattr(v, "shape", ()) or ()))]


def _signal(k: int, start, t: float) -> float:
    """The same smooth input for both versions: start + 0.1 sin(2 pi (k+1) 7 t), k = the
    scalar's position among the FMI 2 inputs."""
    return float(start or 0.0) + 0.1 * np.sin(2 * np.pi * (k + 1) * 7 * t)


_ACCESSOR = {"Float64": "Float64", "Real": "Real", "Int32": "Int32", "Integer": "Integer",
             "Boolean": "Boolean"}


def _count(v) -> int:
    return int(np.prod(getattr(v, "shape", ()) or ()))


class _Io:
    """Inputs set and values read by scalar name, through whole FMI 3 array variables, one
    get/set call per variable type (Float64/Real, Int32/Integer, Boolean)."""

    def __init__(self, fmu, md, names: list[str]):
        self.fmu, self.v3, self.names = fmu, md.fmiVersion == "3.0", names
        scal = {n: (v, i) for n, v, i in _scalars(md)}
        by_type: dict[str, list] = {}
        for v in dict.fromkeys(scal[n][0] for n in names):
            by_type.setdefault(v.type, []).append(v)
        self.groups, self.where = [], {}
        for g, (vtype, vs) in enumerate(by_type.items()):
            flat = [(v.name, i) for v in vs for i in range(_count(v))]
            self.groups.append((vtype, [v.valueReference for v in vs], len(flat)))
            for n in names:
                v, i = scal[n]
                if v.type == vtype:
                    self.where[n] = (g, flat.index((v.name, i)))

    def _fn(self, op: str, vtype: str):
        return getattr(self.fmu, op + _ACCESSOR[vtype])

    def get(self) -> np.ndarray:
        vals = [np.asarray(self._fn("get", t)(vrs, n) if self.v3 else self._fn("get", t)(vrs), float)
                for t, vrs, n in self.groups]
        return np.array([vals[g][p] for g, p in (self.where[n] for n in self.names)])

    def set(self, values) -> None:
        bufs = [np.zeros(n) for _, _, n in self.groups]
        for name, x in zip(self.names, values):
            g, p = self.where[name]
            bufs[g][p] = x
        for (t, vrs, _), buf in zip(self.groups, bufs):
            typed = ([bool(x) for x in buf] if t == "Boolean" else
                     [int(x) for x in buf] if t in ("Int32", "Integer") else list(buf))
            self._fn("set", t)(vrs, typed)


def _simulate(path, fmi_type: str, stop: float = STOP) -> dict[str, np.ndarray]:
    """Inputs set, then outputs and locals recorded at every t_k = k STEP; Co-Simulation:
    doStep, Model Exchange: explicit Euler at STEP. Driven through fmpy's FMU classes
    (fmpy's simulate_fmu cannot feed FMI 3 array inputs of different lengths: its Input
    stacks all Float64 signals into one array)."""
    from fmpy.fmi2 import FMU2Model

    d = _unzipped(path)
    md = read_model_description(d)
    v3 = md.fmiVersion == "3.0"
    iface = md.coSimulation if fmi_type == "CoSimulation" else md.modelExchange
    cls = {(True, "CoSimulation"): FMU3Slave, (True, "ModelExchange"): FMU3Model,
           (False, "CoSimulation"): FMU2Slave, (False, "ModelExchange"): FMU2Model}[v3, fmi_type]
    fmu = cls(guid=md.guid, unzipDirectory=d, modelIdentifier=iface.modelIdentifier,
              instanceName="run")
    fmu.instantiate()
    if v3:
        fmu.enterInitializationMode(startTime=0.0)
    else:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    scal = _scalars(md)
    ins = [(n, v, i) for n, v, i in scal if v.causality == "input"]
    starts = [(v.start.split()[i] if v3 and v.start else v.start) for _, v, i in ins]
    rec = [n for n, v, _ in scal
           if v.causality == "output" or (v.causality == "local" and "der(" not in n)]
    i_in, i_rec = _Io(fmu, md, [n for n, _, _ in ins]), _Io(fmu, md, rec)
    me = fmi_type == "ModelExchange"
    if me:
        fmu.enterContinuousTimeMode()
        nx = md.numberOfContinuousStates
        x, dx = (ctypes.c_double * nx)(), (ctypes.c_double * nx)()
        fmu.getContinuousStates(x, nx)
    out = []
    for k in range(round(stop / STEP) + 1):
        t = k * STEP
        if ins:
            i_in.set([_signal(j, s0, t) if v.type in ("Real", "Float64") else float(t >= stop / 2)
                      for j, ((_, v, _), s0) in enumerate(zip(ins, starts))])  # a flag: off, then on
        out.append(i_rec.get())
        if me:
            (fmu.getContinuousStateDerivatives if v3 else fmu.getDerivatives)(dx, nx)
            for j in range(nx):
                x[j] += STEP * dx[j]
            fmu.setTime(t + STEP)
            fmu.setContinuousStates(x, nx)
        else:
            fmu.doStep(t, STEP)
    fmu.terminate()
    fmu.freeInstance()
    out = np.array(out)
    return {n: out[:, j] for j, n in enumerate(rec)}


def _compare(r3, r2, stop: float = STOP):
    assert list(r3) == list(r2)
    for name in r2:
        assert len(r3[name]) == len(r2[name]) == round(stop / STEP) + 1
        np.testing.assert_allclose(r3[name], r2[name], rtol=1e-12, atol=1e-12, err_msg=name)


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
    # element by element, the FMI 3 variables are the FMI 2 scalars (names, attributes, starts)
    fields = ("causality", "variability", "initial", "unit", "min", "max")
    s3, s2 = _scalars(md3), _scalars(md2)
    rows3 = {n: (*(getattr(v, f) for f in fields), v.start.split()[i] if v.start else None)
             for n, v, i in s3}
    rows2 = {n: (*(getattr(v, f) for f in fields), v.start) for n, v, _ in s2}
    assert rows3 == rows2 and len(rows3) == len(s3)  # (interleaved families, e.g. m, com, I,
    # are listed at their first element: the order of the scalars may differ)
    # types: Real -> Float64, Integer -> Int32, Boolean -> Boolean (the on/off flags)
    type3 = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
    assert {n: v.type for n, v, _ in s3} == {n: type3[v.type] for n, v, _ in s2}
    vr2 = {v.name: v.valueReference for v in md2.modelVariables}
    for n, v, i in s3:
        if i == 0:  # an FMI 3 variable's value reference is its first element's FMI 2 one
            assert v.valueReference == vr2[n]
        if not v.shape:
            assert v.description == md2.modelVariables[list(vr2).index(n)].description
    # arrays where the family is complete; scalars where it is not (Cartesian: q[8], q[9] only)
    shapes = {v.name: v.shape for v in md3.modelVariables if v.shape}
    if name == "SphericalPendulumRobot":
        assert shapes["q"] == shapes["der(q)"] == (9,) and shapes["com"] == (9, 3)
        assert shapes["tau"] == (7,)
    if name == "SphericalPendulumCartesian":
        assert "q" not in shapes and {"q[8]", "q[9]", "der(q[8])"} <= {v.name for v in md3.modelVariables}
        assert shapes["r"] == shapes["der(r)"] == (3,)
    if name == "CascadeStabilizer":  # e_z[1..3] in m, e_z[4..6] dimensionless: no one unit
        assert "e_z" not in shapes and shapes["q_meas"] == (9,)
    assert len(shapes) > 0
    # the derivative attribute names the same state, element by element
    owner3 = {n: (v, i) for n, v, i in s3}
    der3 = {n: element_names(v.derivative.name, v.derivative.shape)[i]
            for n, v, i in s3 if v.derivative}
    der2 = {v.name: v.derivative.name for v in md2.modelVariables if v.derivative}
    assert der3 == der2 and (len(der3) > 0) == (name not in CONTROLLERS)
    # FMI 3 dependencies are between whole variables: the union of the elements' FMI 2 ones
    def deps3(us):
        return {u.variable.name: sorted(d.name for d in u.dependencies or []) for u in us}

    def deps2(us):
        out = {}
        for u in us:
            dst = out.setdefault(owner3[u.variable.name][0].name, set())
            dst.update(owner3[d.name][0].name for d in u.dependencies or [])
        return {k: sorted(v) for k, v in out.items()}

    assert deps3(md3.outputs) == deps2(md2.outputs)
    assert deps3(md3.derivatives) == deps2(md2.derivatives)
    assert deps3(md3.initialUnknowns) == deps2(md2.initialUnknowns)
    # the continuous states keep the core's order (ContinuousStateDerivative, flattened)
    flat = [n for u in md3.derivatives for n in element_names(u.variable.name, u.variable.shape)]
    assert flat == [u.variable.name for u in md2.derivatives]


def test_fmpy_simulate_fmu_runs_the_fmi3_fmu_with_array_inputs(fmu3, fmu2):
    """fmpy's own simulate_fmu on an FMU whose inputs are arrays of one length (q, qd)."""
    p3, p2 = fmu3("Sensors"), fmu2("Sensors")
    t = np.arange(0.0, STOP + STEP / 2, STEP)
    wave = np.array([0.1 * np.sin(2 * np.pi * (k + 1) * 7 * t) for k in range(9)]).T
    sig3 = np.zeros(len(t), dtype=[("time", float), ("q", float, (9,)), ("qd", float, (9,))])
    sig2 = np.zeros(len(t), dtype=[("time", float)] + [(f"{b}[{k}]", float) for b in ("q", "qd")
                                                         for k in range(1, 10)])
    sig3["time"] = sig2["time"] = t
    sig3["q"], sig3["qd"] = wave, 2 * wave
    for k in range(9):
        sig2[f"q[{k + 1}]"], sig2[f"qd[{k + 1}]"] = wave[:, k], 2 * wave[:, k]
    r3 = simulate_fmu(_unzipped(p3), stop_time=STOP, output_interval=STEP, input=sig3,
                      output=["q_meas", "qd_meas"])
    r2 = simulate_fmu(_unzipped(p2), stop_time=STOP, output_interval=STEP, input=sig2,
                      output=[f"{b}[{k}]" for b in ("q_meas", "qd_meas") for k in range(1, 10)])
    assert r3["q_meas"].shape == (len(t), 9)
    for k in range(9):
        np.testing.assert_array_equal(r3["q_meas"][:, k], r2[f"q_meas[{k + 1}]"])
        np.testing.assert_array_equal(r3["qd_meas"][:, k], r2[f"qd_meas[{k + 1}]"])
    assert np.ptp(r3["qd_meas"]) > 0.1


@pytest.mark.parametrize("fmi_type", ["ModelExchange", "CoSimulation"])
def test_fmpy_simulate_fmu_runs_the_fmi3_plant_with_array_states_and_inputs(fmu3, fmu2, fmi_type):
    """fmpy's own simulate_fmu (Model Exchange: its Euler solver over the array states q, qd
    and der(q), der(qd)) with the array input tau; F_ext stays at its start value (fmpy's Input
    cannot feed arrays of different lengths at once)."""
    p3, p2 = fmu3("SphericalPendulumRobot"), fmu2("SphericalPendulumRobot")
    t = np.arange(0.0, STOP + STEP / 2, STEP)
    wave = np.array([0.5 * np.sin(2 * np.pi * (k + 1) * 3 * t) for k in range(7)]).T
    sig3 = np.zeros(len(t), dtype=[("time", float), ("tau", float, (7,))])
    sig2 = np.zeros(len(t), dtype=[("time", float)] + [(f"tau[{k}]", float) for k in range(1, 8)])
    sig3["time"] = sig2["time"] = t
    sig3["tau"] = wave
    for k in range(7):
        sig2[f"tau[{k + 1}]"] = wave[:, k]
    kw = dict(fmi_type=fmi_type, stop_time=STOP, output_interval=STEP)
    if fmi_type == "ModelExchange":
        kw.update(solver="Euler", step_size=STEP)
    r3 = simulate_fmu(_unzipped(p3), input=sig3, output=["q", "qd", "r"], **kw)
    r2 = simulate_fmu(_unzipped(p2), input=sig2, output=[f"{b}[{k}]" for b, n in
                                                         (("q", 9), ("qd", 9), ("r", 3))
                                                         for k in range(1, n + 1)], **kw)
    assert r3["q"].shape == (len(t), 9)
    for b, n in (("q", 9), ("qd", 9), ("r", 3)):
        for k in range(n):
            np.testing.assert_allclose(r3[b][:, k], r2[f"{b}[{k + 1}]"], rtol=1e-12, atol=1e-12)
    assert np.ptp(r3["qd"]) > 1e-3


# ------------------------------------------------------------------ results equal FMI 2


@pytest.mark.parametrize("name", PLANTS)
@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_plant_results_equal_the_fmi2_fmu(fmu3, fmu2, name, fmi_type):
    stop = ME_STOP.get(name, STOP) if fmi_type == "ModelExchange" else STOP
    r3, r2 = _simulate(fmu3(name), fmi_type, stop), _simulate(fmu2(name), fmi_type, stop)
    _compare(r3, r2, stop)
    moved = max(np.ptp(r2[n]) for n in r2)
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


def _status(call, *args) -> int:
    try:
        call(*args)
    except FMICallException as e:
        return e.status
    return 0


def _size(v) -> int:
    return int(np.prod(v.shape)) if v.shape else 1


def test_directional_derivatives_equal_the_fmi2_ones_and_finite_differences(fmu3, fmu2):
    """Knowns and unknowns are FMI 3 array variables (q, qd, tau, F_ext -> der(q), der(qd),
    r): the seed has one value per element, the sensitivity one per unknown element."""
    path3, path2 = fmu3("SphericalPendulumRobot"), fmu2("SphericalPendulumRobot")
    md3, md2 = read_model_description(str(path3)), read_model_description(str(path2))
    var3 = {v.name: v for v in md3.modelVariables}
    vr2 = {v.name: v.valueReference for v in md2.modelVariables}
    states = [var3["q"], var3["qd"]]
    ins = [v for v in md3.modelVariables if v.causality == "input"]
    unknowns = [var3["der(q)"], var3["der(qd)"], var3["r"]]
    assert all(v.shape for v in states + ins + unknowns)
    # the same knowns and unknowns as FMI 2 scalars, element by element
    known2 = [vr2[n] for v in states + ins for n in element_names(v.name, v.shape)]
    unknown2 = [vr2[n] for v in unknowns for n in element_names(v.name, v.shape)]
    knowns = states + ins
    kvr, uvr = [v.valueReference for v in knowns], [v.valueReference for v in unknowns]
    nk, nu = sum(map(_size, knowns)), sum(map(_size, unknowns))
    f3, f2 = _slave3(path3), _slave2(path2)
    rng = np.random.default_rng(1)
    tau = list(rng.uniform(-3, 3, sum(map(_size, ins))))
    f3.setFloat64([v.valueReference for v in ins], tau)
    f2.setReal([vr2[n] for v in ins for n in element_names(v.name, v.shape)], tau)
    for k in range(20):
        f3.doStep(k * STEP, STEP)
        f2.doStep(k * STEP, STEP)
    jac3 = np.empty((nu, nk))
    for j in range(nk):  # seed by seed, as CVODE-type importers ask
        seed = np.zeros(nk)
        seed[j] = 1.0
        d3 = f3.getDirectionalDerivative(uvr, kvr, list(seed), nu)
        d2 = f2.getDirectionalDerivative(unknown2, [known2[j]], [1.0])
        assert list(d3) == list(d2)  # bit for bit: the same core answers both
        jac3[:, j] = d3
    # all seeds at once: J times the seed (the core adds the seeds of every known)
    seed = rng.normal(size=nk)
    np.testing.assert_allclose(f3.getDirectionalDerivative(uvr, kvr, list(seed), nu), jac3 @ seed,
                               rtol=1e-12, atol=1e-12)
    # an independent check of one column: central differences of der(x) in the input tau[1]
    h = 1e-6
    col = sum(map(_size, states))
    in_vr = [v.valueReference for v in ins]
    u0 = f3.getFloat64(in_vr, len(tau))
    vals = []
    for sgn in (+1, -1):
        u = list(u0)
        u[0] += sgn * h
        f3.setFloat64(in_vr, u)
        vals.append(np.array(f3.getFloat64(uvr, nu)))
    f3.setFloat64(in_vr, u0)
    np.testing.assert_allclose(jac3[:, col], (vals[0] - vals[1]) / (2 * h), rtol=1e-5, atol=1e-6)
    assert np.abs(jac3[:, col]).max() > 1e-3
    for f in (f3, f2):
        f.terminate()
        f.freeInstance()


@pytest.mark.parametrize("name", ["SphericalPendulumRobot", "CascadeStabilizer"])
def test_fmu_state_serialization_round_trip_reproduces_the_continuation(fmu3, name):
    path = fmu3(name)
    md = read_model_description(str(path))
    scal = [(n, v, i) for n, v, i in _scalars(md) if v.causality in ("input", "output")]
    ins = [(v, i) for _, v, i in scal if v.causality == "input"]
    real = np.array([v.type == "Float64" for v, _ in ins])
    # Float64 inputs around their starts; the on/off inputs (enable) on
    start = np.array([float(v.start.split()[i]) if v.type == "Float64" and v.start else 1.0
                      for v, i in ins])
    fmu = _slave3(path)
    i_in = _Io(fmu, md, [n for n, v, _ in scal if v.causality == "input"])
    i_out = _Io(fmu, md, [n for n, v, _ in scal if v.causality == "output"])
    rng = np.random.default_rng(0)
    sig = [start + real * rng.uniform(-0.1, 0.1, len(start)) for _ in range(60)]

    def run(k0, k1):
        out = []
        for k in range(k0, k1):
            i_in.set(sig[k])
            fmu.doStep(k * STEP, STEP)
            out.append(i_out.get())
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
    fmu.terminate()
    fmu.freeInstance()
    assert np.array_equal(first, again) and np.ptp(first) > 0


# ------------------------------------------------------------------ bad calls


def test_bad_calls_return_fmi3error_with_a_log_message(fmu3):
    path = fmu3("SphericalPendulumRobot")
    md = read_model_description(str(path))
    var = {v.name: v for v in md.modelVariables}
    vr = {n: v.valueReference for n, v in var.items()}
    n_vr = 1 + max(vr.values()) + sum(_size(v) - 1 for v in md.modelVariables)

    log = _Log()
    f = _slave3(path, log)
    assert _status(f.setFloat64, [vr["q"]], [0.5] * 9) == 3
    assert "fmi3SetFloat64: q[1] (vr 1) is a state and cannot be set" in log.text()

    log = _Log(); f = _slave3(path, log)
    assert _status(f.setFloat64, [vr["tau"]], [0.0, float("nan")] + [0.0] * 5) == 3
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

    # arrays: nValues counts every element of every array variable
    for n_values in (1, 8, 10):
        log = _Log(); f = _slave3(path, log)
        assert _status(f.getFloat64, [vr["q"]], n_values) == 3
        assert (f"fmi3GetFloat64: nValues = {n_values}, but the 1 value references have 9 "
                "values") in log.text()
    log = _Log(); f = _slave3(path, log)
    assert _status(f.setFloat64, [vr["tau"], vr["F_ext"]], [0.0] * 7) == 3
    assert "fmi3SetFloat64: nValues = 7, but the 2 value references have 9 values" in log.text()
    log = _Log(); f = _slave3(path, log)  # q[2]'s FMI 2 value reference is no FMI 3 variable
    assert _status(f.getFloat64, [vr["q"] + 1]) == 3
    assert "value reference 2 (q[2]) is an element of an array variable" in log.text()
    log = _Log(); f = _slave3(path, log)
    assert _status(f.getDirectionalDerivative, [vr["der(q)"]], [vr["tau"]], [1.0] * 7, 8) == 3
    assert "nSensitivity = 8, but the 1 value references have 9 values" in log.text()
    log = _Log(); f = _slave3(path, log)
    assert _status(f.getDirectionalDerivative, [vr["der(q)"]], [vr["tau"]], [1.0], 9) == 3
    assert "nSeed = 1, but the 1 value references have 7 values" in log.text()

    log = _Log(); f = _slave3(path, log)
    assert _status(f.getBoolean, [vr["q"]], 9) == 3
    assert "q (array 9) (vr 1) is a Float64 variable" in log.text()
    log = _Log(); f = _slave3(path, log)
    assert _status(f.getInt32, [vr["g"]]) == 3
    assert "fmi3GetInt32: g (vr " in log.text() and "is a Float64 variable, not Int32" in log.text()

    log = _Log(); f = _slave3(path, log, start=False)
    f.enterInitializationMode(startTime=0.0)
    masses = f.getFloat64([vr["m"]], 9)
    masses[2] = -1.0
    f.setFloat64([vr["m"]], masses)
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
