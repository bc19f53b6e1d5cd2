"""Build the three plant FMUs once (cached in build/fmus like `cosim build`)."""

from __future__ import annotations

import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model, FMU2Slave

from fmu_catalog.build import build_all
from sip_plants.plants import PLANTS

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def plant_fmus() -> dict[str, Path]:
    paths = build_all(ROOT / "build" / "fmus", names=list(PLANTS))
    return {p.stem: p for p in paths}


@pytest.fixture(scope="session")
def definitions():
    return {name: make() for name, make in PLANTS.items()}


class Plant:
    """An extracted plant FMU with name -> value reference lookup and its definition."""

    def __init__(self, path: Path, defn):
        self.path = path
        self.md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.defn = defn
        self.f = ca.Function("f", [defn.x, defn.u, defn.p], [defn.xdot])
        self.p_default = np.array([v.start for v in defn.parameters], float)

    def vrs(self, vars_):
        return [self.vr[v.name] for v in vars_]

    def model(self, name="me") -> FMU2Model:
        fmu = FMU2Model(guid=self.md.guid, unzipDirectory=self.dir, instanceName=name,
                        modelIdentifier=self.md.modelExchange.modelIdentifier)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.enterContinuousTimeMode()
        return fmu

    def slave(self, name="cs", params: dict[str, float] | None = None) -> FMU2Slave:
        fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir, instanceName=name,
                        modelIdentifier=self.md.coSimulation.modelIdentifier)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        if params:
            fmu.setReal([self.vr[k] for k in params], list(params.values()))
        fmu.exitInitializationMode()
        return fmu

    def close(self):
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture(scope="session")
def plants(plant_fmus, definitions):
    out = {name: Plant(plant_fmus[name], definitions[name]) for name in PLANTS}
    yield out
    for p in out.values():
        p.close()
