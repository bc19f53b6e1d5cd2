"""The catalog of the project's FMUs: which plants and controllers there are and where their
definitions live. It sits above the contract and builder (:mod:`fmu_build`), the plant
definitions (:mod:`sip_plants`) and the controller laws (:mod:`pyfmu_controllers`), so that
every import points one way (tests/test_import_layers.py):

    fmu_build.checks, sip_physics (physics)  <-  fmu_build (contract, builder)
        <-  sip_plants, pyfmu_controllers (definitions)  <-  fmu_catalog  <-  cosim (CLI on top)

Importing this package imports no definition and no CasADi: ``cosim build``'s up-to-date
check (:mod:`fmu_catalog.build`) hashes the definition modules' sources without running them.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent  # the folder holding the project's packages
# the project's Python packages (the import closure hashed by the build stays inside them)
PACKAGES = ("sip_physics", "fmu_build", "sip_plants", "pyfmu_controllers", "fmu_catalog")

PLANT_NAMES = ("SphericalPendulumRobot", "SphericalPendulumRobotElastic", "SphericalPendulumRobotQuasiStatic",
               "SphericalPendulumCartesian")
_TVLQR = ("pyfmu_controllers.tvlqr", "pyfmu_controllers.tvlqr_law", "pyfmu_controllers.weights",
          "pyfmu_controllers.trajectory")
# definition modules of each FMU (their import closure is hashed; the modules a definition
# does not import do not trigger its rebuild). A test checks this against the definitions.
DEFINITION_MODULES: dict[str, tuple[str, ...]] = {
    **{name: ("sip_plants.plants",) for name in PLANT_NAMES},
    "Sensors": ("pyfmu_controllers.sensors",),
    "CascadeStabilizer": ("pyfmu_controllers.cascade_law",),
    "CascadeStabilizerNullspace": ("pyfmu_controllers.cascade_law",),
    "Supervisor": ("pyfmu_controllers.supervisor",),
    "SupervisorCostToGo": ("pyfmu_controllers.supervisor",),
    "Disturbance": ("pyfmu_controllers.disturbance",),
    "MeasurementImpairment": ("pyfmu_controllers.impairments",),
    "TorqueImpairment": ("pyfmu_controllers.impairments",),
    "SwingUpLQR": _TVLQR,
    "SwingUpLQRExperiment": _TVLQR,
    "SwingUpLQRFast": _TVLQR + ("pyfmu_controllers.fast_swingup",),
    "SwingUpLQRSmooth": _TVLQR + ("pyfmu_controllers.fast_swingup",),
    "SwingUpLQRSmoothLag": _TVLQR + ("pyfmu_controllers.fast_swingup", "pyfmu_controllers.sensors"),
}
FMU_NAMES = tuple(DEFINITION_MODULES)
TVLQR_NAMES = ("SwingUpLQR", "SwingUpLQRExperiment")
# TVLQRs around other committed trajectories: FMU name -> artifact (relative to ROOT)
TRAJECTORY_VARIANTS = {"SwingUpLQRFast": "pyfmu_controllers/data/swingup_fast_trajectory.npz",
                       "SwingUpLQRSmooth": "pyfmu_controllers/data/swingup_smooth_trajectory.npz",
                       "SwingUpLQRSmoothLag": "pyfmu_controllers/data/swingup_smooth_trajectory.npz"}
_CONTROLLER_CATALOG = "fmu_catalog.controllers"  # builds every controller definition


def plant_definitions() -> dict:
    """FMU name -> factory ``(pset=None) -> Component`` of every plant."""
    from sip_plants.plants import PLANTS

    return dict(PLANTS)


def controller_definitions(pset=None, trajectory=None, variants=()) -> dict:
    """FMU name -> sampled Component of every controller (TVLQRs only with a trajectory;
    ``variants``: names of TRAJECTORY_VARIANTS to define too)."""
    from .controllers import controller_definitions as defs

    return defs(pset, trajectory, variants=variants)
