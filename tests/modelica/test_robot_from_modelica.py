"""The robot plants from modelica/SIPCosim (BLT sorting, sip_plants.blt) against the
Python-built plants of sip_plants.plants, which tests/model checks against the thesis's
Lagrangian matrices and Pinocchio.

- the CasADi definitions: xdot, the output r, the Jacobian d(xdot; r)/d(x; u) (the Python
  plants' is hand-derived, sip_physics/dynamics_derivatives) and x0 at 20 random states, inputs and parameters
  perturbed by up to 10 % (every FMU parameter, including the DH-frame inertial data of bodies
  1-6 that the factory maps onto the records' URDF-frame data), to 1e-9 relative;
- the rigid robot's FMU (the route of cosim build --from modelica, compiled at -O0 to save 35 s),
  driven through fmpy's fmi2GetDerivatives with perturbed parameters, and a 0.3 s fmpy
  simulate_fmu, against the Python-built FMU;
- both robots' FMUs built by the command itself (-O2, 40 s each) the same way, under ``-m slow``.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Model

from cosim.cli import main
from fmu_build.validate import validate_fmu
from fmu_catalog.build import build_all
from sip_plants import from_modelica as fm
from sip_plants import plants

ROOT = Path(__file__).resolve().parents[2]
REL = 1e-9
PYTHON = {"SphericalPendulumRobot": plants.rigid_plant, "SphericalPendulumRobotElastic": plants.elastic_plant}


@pytest.fixture(scope="module")
def definitions():
    """name -> (Modelica-built, Python-built) Component."""
    return {n: (fm.FACTORIES[n](), PYTHON[n]()) for n in PYTHON}


def rel_err(a, b) -> float:
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def perturbed(rng, names: list[str], p0: np.ndarray) -> np.ndarray:
    """Every parameter times 1 + U(-0.1, 0.1); the six inertia entries of a body by one common
    factor, so that the tensor stays physical (the FMUs check the triangle inequalities, which
    the thin rod, body 9, almost meets with equality)."""
    factor = 1 + 0.1 * rng.uniform(-1, 1, p0.size)
    body = {}
    for k, n in enumerate(names):
        if n.startswith("I["):
            factor[k] = body.setdefault(n.split(",")[0], factor[k])
    return p0 * factor


def random_point(rng, nx, nu, names, p0):
    x = rng.uniform(-2, 2, nx)
    u = rng.uniform(-5, 5, nu)
    return x, u, perturbed(rng, names, p0)


@pytest.mark.parametrize("name", list(PYTHON))
def test_definition_equals_the_python_plant(definitions, name):
    mo, py = definitions[name]
    assert [v.name for v in mo.parameters] == [v.name for v in py.parameters]  # every parameter mapped
    assert [v.name for v in mo.states + mo.inputs + mo.outputs] == [v.name for v in py.states + py.inputs + py.outputs]
    p0 = np.array([v.start for v in py.parameters], float)
    names = [v.name for v in py.parameters]
    # defaults: .mo values (the DH-frame inertial data evaluated by the records) = TOML values
    assert np.array([v.start for v in mo.parameters]) == pytest.approx(p0, rel=1e-15, abs=1e-300)
    # the Jacobians: Modelica's by the implicit function theorem, Python's hand-derived
    fa = ca.Function("mo", [mo.x, mo.u, mo.p], [mo.xdot, mo.y, mo.jacobian])
    fb = ca.Function("py", [py.x, py.u, py.p], [py.xdot, py.y, py.jacobian])
    rng = np.random.default_rng(13)
    worst = [0.0, 0.0, 0.0]
    for _ in range(20):
        x, u, p = random_point(rng, mo.x.numel(), mo.u.numel(), names, p0)
        for k, (a, b) in enumerate(zip(fa(x, u, p), fb(x, u, p))):
            worst[k] = max(worst[k], rel_err(a, b))
    print(f"{name}: max relative error xdot {worst[0]:.1e}, r {worst[1]:.1e}, Jacobian {worst[2]:.1e}")
    assert max(worst) < REL
    # a derivative wrong by 1e-6 would be seen
    assert rel_err(np.array(fa(x, u, p)[0]) * (1 + 1e-6), fb(x, u, p)[0]) > 10 * REL


def test_initial_state_rigid(definitions):
    mo, py = definitions["SphericalPendulumRobot"]
    p0 = np.array([v.start for v in py.parameters], float)
    names = [v.name for v in py.parameters]
    rng = np.random.default_rng(3)
    for p in [p0] + [perturbed(rng, names, p0) for _ in range(5)]:
        assert rel_err(mo.initial_state(p), py.initial_state(p)) < 1e-15


def test_initial_state_elastic_holds_the_links_at_rest(definitions):
    """The Modelica initialization (q = q0, qd = qd0, thetad = qd0, der(qd[1..7]) = 0) gives the
    Python FMU's rest motor angles theta = q0 + K^-1 g_r(q0) at the default parameters (pendulum
    at rest in its equilibrium); at other postures, where the pendulum is not in equilibrium,
    it differs from that formula (it holds the pendulum's reaction too), and the Python plant's
    link accelerations 1..7 at the Modelica x0 are zero."""
    mo, py = definitions["SphericalPendulumRobotElastic"]
    p0 = np.array([v.start for v in py.parameters], float)
    names = [v.name for v in py.parameters]
    assert rel_err(mo.initial_state(p0), py.initial_state(p0)) < 1e-12
    f_py = ca.Function("py", [py.x, py.u, py.p], [py.xdot])
    rng = np.random.default_rng(4)
    for _ in range(5):
        p = perturbed(rng, names, p0)
        x0 = mo.initial_state(p)
        qdd = np.array(f_py(x0, np.zeros(9), p)).ravel()[9:18]
        gravity = np.array(f_py(py.initial_state(p), np.zeros(9), p)).ravel()[9:18]  # for scale
        assert np.max(np.abs(qdd[:7])) < 1e-9 * max(1.0, np.max(np.abs(gravity)))
        assert rel_err(x0[:18], py.initial_state(p)[:18]) < 1e-15  # q0, qd0 as given


# ---------------------------------------------------------------------------------- FMUs


def build(name: str, tmp_path_factory, quick: bool = False) -> tuple[Path, Path]:
    """(Modelica-built, Python-built) FMU. ``quick``: compiled at -O0 (3 s instead of 40 s; the
    same numbers, the runtime has no fast-math); else by the command ``cosim build --from modelica``."""
    out = tmp_path_factory.mktemp("fmus-modelica")
    if quick:
        fm.build_from_modelica(out, names=[name], opt_level="-O0")
    else:
        assert main(["build", "--from", "modelica", name, "--out", str(out), "--quiet"]) == 0
    return out / f"{name}.fmu", build_all(ROOT / "build" / "fmus", names=[name])[0]


class Me:
    """One FMU through fmpy's Model Exchange calls; parameters set before initialization."""

    def __init__(self, path: Path):
        self.md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.params = [v.name for v in self.md.modelVariables if v.causality == "parameter"]
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]
        self.n = self.md.numberOfContinuousStates

    def derivatives(self, params: dict[str, float], x, u) -> np.ndarray:
        fmu = FMU2Model(guid=self.md.guid, unzipDirectory=self.dir, instanceName="me",
                        modelIdentifier=self.md.modelExchange.modelIdentifier)
        fmu.instantiate()
        try:
            fmu.setupExperiment(startTime=0.0)
            fmu.setReal([self.vr[k] for k in params], list(params.values()))
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            fmu.enterContinuousTimeMode()
            fmu.setReal([self.vr[k] for k in self.inputs], list(u))
            fmu.setContinuousStates((ctypes.c_double * self.n)(*x), self.n)
            dx = (ctypes.c_double * self.n)()
            fmu.getDerivatives(dx, self.n)
            fmu.terminate()
            return np.array(dx)
        finally:
            fmu.freeInstance()


def check_fmus(mo_path: Path, py_path: Path):
    assert validate_fmu(mo_path) == []
    a, b = read_model_description(str(mo_path)), read_model_description(str(py_path))
    va = [(v.name, v.causality, v.variability, getattr(v, "unit", None)) for v in a.modelVariables]
    vb = [(v.name, v.causality, v.variability, getattr(v, "unit", None)) for v in b.modelVariables]
    assert va == vb
    mo, py = Me(mo_path), Me(py_path)
    starts = {v.name: float(v.start) for v in b.modelVariables if v.causality == "parameter"}
    p0 = np.array(list(starts.values()))
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(20):
        params = dict(zip(starts, perturbed(rng, list(starts), p0)))
        x = rng.uniform(-2, 2, py.n)
        u = rng.uniform(-5, 5, len(py.inputs))
        worst = max(worst, rel_err(mo.derivatives(params, x, u), py.derivatives(params, x, u)))
    print(f"{mo_path.name}: fmi2GetDerivatives max relative error {worst:.1e}")
    assert worst < REL
    # a short simulation from the default start, torque on joint 2 and a push on the rod
    push = {"tau[2]": 2.0, "F_ext[1]": 0.5}
    inputs = np.array([(0.0,) + (0.0,) * len(py.inputs), (0.3,) + tuple(push.get(n, 0.0) for n in py.inputs)],
                      dtype=[("time", float)] + [(n, float) for n in py.inputs])
    kw = dict(stop_time=0.3, output_interval=1e-3, input=inputs, output=[f"q[{i}]" for i in range(1, 10)])
    ra, rb = simulate_fmu(str(mo_path), **kw), simulate_fmu(str(py_path), **kw)
    qa = np.array([ra[f"q[{i}]"] for i in range(1, 10)])
    qb = np.array([rb[f"q[{i}]"] for i in range(1, 10)])
    moved = np.max(np.abs(qb[:, -1] - qb[:, 0]))
    print(f"{mo_path.name}: simulate_fmu 0.3 s: max |q_mo - q_py| {np.max(np.abs(qa - qb)):.1e} rad "
          f"(motion {moved:.2f} rad)")
    assert moved > 0.01  # it moved
    assert np.max(np.abs(qa - qb)) < 1e-9


def test_rigid_fmu_equals_the_python_built_fmu(tmp_path_factory):
    check_fmus(*build("SphericalPendulumRobot", tmp_path_factory, quick=True))


@pytest.mark.slow
@pytest.mark.parametrize("name", list(PYTHON))
def test_fmu_built_by_the_command_equals_the_python_built_fmu(tmp_path_factory, name):
    check_fmus(*build(name, tmp_path_factory))
