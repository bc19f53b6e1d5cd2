"""FMI 3.0 FMUs of the project, built once per session into build/fmus3 (like `cosim build
--fmi 3`, cached by hash), beside the FMI 2.0 ones of build/fmus."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# the default run covers one rigid-body plant, the Cartesian plant and every controller; the
# elastic and quasi-static plants share the rigid plant's code path (and cost ~45 s to build)
SLOW_PLANTS = ("SphericalPendulumRobotElastic", "SphericalPendulumRobotQuasiStatic")


class _Built:
    """Builds the requested FMUs of one FMI version on first use (each FMU once)."""

    def __init__(self, out: Path, fmi_version: int) -> None:
        self.out, self.fmi_version, self.done = out, fmi_version, set()

    def __call__(self, name: str) -> Path:
        if name not in self.done:
            from fmu_catalog.build import build_report

            build_report(self.out, names=[name], fmi_version=self.fmi_version)
            self.done.add(name)
        return self.out / f"{name}.fmu"


@pytest.fixture(scope="session")
def fmu3():
    """fmu3(name) -> path of the FMI 3.0 FMU (build/fmus3)."""
    return _Built(ROOT / "build" / "fmus3", 3)


@pytest.fixture(scope="session")
def fmu2():
    """fmu2(name) -> path of the FMI 2.0 FMU (build/fmus)."""
    return _Built(ROOT / "build" / "fmus", 2)
