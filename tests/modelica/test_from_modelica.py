"""`cosim build --from modelica`: SphericalPendulumCartesian from modelica/SIPCosim through pymoca,
CasADi code generation and the project's runtime, against the Python-built FMU (issue 13).

Both FMUs are driven through fmpy's Model Exchange calls at 100 random states and inputs near
the operating point; their derivatives agree to 1e-12 relative to the size of the derivative.
(Two exact formulations of the same dynamics cannot agree much closer: the Python model's own
Lagrangian mass matrix and its composite-rigid-body one differ by 4e-13 at these states.)
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model

from cosim.cli import main
from fmu_catalog.build import build_all
from fmu_build.validate import validate_fmu

ROOT = Path(__file__).resolve().parents[2]
NAME = "SphericalPendulumCartesian"
R0 = np.array([0.7621600689897066, 0.005, 0.0])


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus-modelica")
    assert main(["build", "--from", "modelica", NAME, "--out", str(out), "--quiet"]) == 0
    python_built = build_all(ROOT / "build" / "fmus", names=[NAME])[0]
    return out / f"{NAME}.fmu", python_built


class Me:
    def __init__(self, path: Path):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.start = {v.name: v.start for v in self.md.modelVariables}
        self.fmu = FMU2Model(guid=self.md.guid, unzipDirectory=extract(str(path)), instanceName="me",
                             modelIdentifier=self.md.modelExchange.modelIdentifier)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.fmu.enterContinuousTimeMode()
        self.n = self.md.numberOfContinuousStates

    def states(self):
        x = (ctypes.c_double * self.n)()
        self.fmu.getContinuousStates(x, self.n)
        return np.array(x)

    def derivatives(self, x, inputs: dict[str, float]):
        self.fmu.setReal([self.vr[k] for k in inputs], list(inputs.values()))
        self.fmu.setContinuousStates((ctypes.c_double * self.n)(*x), self.n)
        dx = (ctypes.c_double * self.n)()
        self.fmu.getDerivatives(dx, self.n)
        return np.array(dx)


def test_modelica_fmu_is_valid_and_has_the_python_fmus_interface(fmus):
    mo, py = fmus
    assert validate_fmu(mo) == []
    a, b = read_model_description(str(mo)), read_model_description(str(py))
    va = [(v.name, v.causality, v.variability, v.unit if hasattr(v, "unit") else None) for v in a.modelVariables]
    vb = [(v.name, v.causality, v.variability, v.unit if hasattr(v, "unit") else None) for v in b.modelVariables]
    assert va == vb
    # parameter defaults: the Modelica ones (from the .mo files) equal the Python ones (TOML)
    starts_a = {v.name: float(v.start) for v in a.modelVariables if v.causality == "parameter"}
    starts_b = {v.name: float(v.start) for v in b.modelVariables if v.causality == "parameter"}
    assert starts_a == starts_b


def test_derivatives_equal_the_python_built_fmu(fmus):
    mo, py = Me(fmus[0]), Me(fmus[1])
    assert np.array_equal(mo.states(), py.states())  # initial state x0(p) of both routes
    rng = np.random.default_rng(1)
    inputs = [v.name for v in py.md.modelVariables if v.causality == "input"]
    worst = 0.0
    for _ in range(100):
        x = np.r_[rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2), R0 + rng.uniform(-0.2, 0.2, 3),
                  rng.uniform(-1, 1, 3)]
        u = dict(zip(inputs, rng.uniform(-5, 5, len(inputs))))
        a, b = mo.derivatives(x, u), py.derivatives(x, u)
        worst = max(worst, np.max(np.abs(a - b)) / (1 + np.max(np.abs(b))))
    print(f"max |xdot_modelica - xdot_python| / (1 + |xdot|) = {worst:.2e}")
    assert worst < 1e-12


def test_build_from_modelica_names_what_it_cannot_build(capsys):
    from sip_plants.from_modelica import ModelicaError, build_from_modelica

    with pytest.raises(ModelicaError, match="no Modelica build route for \\['Sensors'\\]"):
        build_from_modelica(Path("unused"), names=["Sensors"])


def test_cli_reports_a_missing_modelica_source(monkeypatch, tmp_path, capsys):
    from sip_plants import from_modelica

    monkeypatch.setattr(from_modelica, "modelica_dir", lambda: (_ for _ in ()).throw(
        from_modelica.ModelicaError("modelica/SIPCosim/package.mo not found: the Modelica route needs a source checkout")))
    assert main(["build", "--from", "modelica", "--out", str(tmp_path), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "cosim build: modelica/SIPCosim/package.mo not found" in err
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_cli_names_the_fmus_that_have_a_modelica_route(tmp_path, capsys):
    assert main(["build", "--from", "modelica", "Sensors", "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert ("cosim build: 'Sensors' has no Modelica build route; --from modelica builds "
            "SphericalPendulumCartesian, SphericalPendulumRobot, SphericalPendulumRobotElastic") in err
    assert not list(tmp_path.iterdir())
