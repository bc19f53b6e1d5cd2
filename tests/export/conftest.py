"""Shared exports of the default scenario, built once per test session (compiling the whole
fused loop takes about 10 s: the plant's generated C dominates)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from cosim.export.fused import build_fused
from cosim.export.ssp import build_ssp
from cosim.scenario import load_scenario, resolve

ROOT = Path(__file__).resolve().parents[2]
FMU_DIR = Path(os.environ.get("COSIM_TEST_FMU_DIR", ROOT / "build" / "fmus"))
SCENARIO = "thesis-stabilization"
CONTROLLERS = ["sensors", "swingup", "cascade", "supervisor"]
MODELS = ["SphericalPendulumRobot", "Sensors", "SwingUpLQR", "CascadeStabilizer", "Supervisor",
          "Disturbance"]


@pytest.fixture(scope="session")
def resolved():
    from fmu_catalog.build import build_all

    build_all(FMU_DIR, names=MODELS)  # no-op when current (hash stamps)
    return resolve(load_scenario(SCENARIO), fmu_dir=FMU_DIR)


@pytest.fixture(scope="session")
def export_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("export")


@pytest.fixture(scope="session")
def fused_loop(resolved, export_dir) -> Path:
    """Every component of the default scenario in one FMU."""
    return build_fused(resolved, export_dir / "loop.fmu")


@pytest.fixture(scope="session")
def fused_controller(resolved, export_dir) -> Path:
    """sensors, swingup, cascade, supervisor in one FMU."""
    return build_fused(resolved, export_dir / "controller.fmu", only=CONTROLLERS)


@pytest.fixture(scope="session")
def ssp_fused(resolved, export_dir, fused_controller) -> Path:
    """The default scenario as an SSP with the controllers fused."""
    return build_ssp(resolved, export_dir / "loop.ssp", fuse=CONTROLLERS,
                     fused_fmu=fused_controller)


@pytest.fixture(scope="session")
def master_gs(resolved):
    """`cosim run` of the default scenario: the master on the separate FMUs."""
    from cosim.master import simulate

    return simulate(resolved)


@pytest.fixture(scope="session")
def fused_loop3(resolved, export_dir) -> Path:
    """The whole loop as an FMI 3.0 fused FMU (cosim export --fmu --fmi 3)."""
    return build_fused(resolved, export_dir / "loop3.fmu", fmi_version=3)


@pytest.fixture(scope="session")
def fused_controller3(resolved, export_dir) -> Path:
    """sensors, swingup, cascade, supervisor in one FMI 3.0 FMU."""
    return build_fused(resolved, export_dir / "controller3.fmu", only=CONTROLLERS, fmi_version=3)
