import pytest

from sip_physics.parameters import load_parameter_set


@pytest.fixture(scope="session")
def pset():
    """The default parameter set (sip_physics/data/default.toml)."""
    return load_parameter_set()


@pytest.fixture(scope="session")
def project_fmus():
    """Every project FMU, built once into build/fmus (cached by hash, like `cosim build`)."""
    from pathlib import Path

    from fmu_catalog.build import build_all

    out = Path(__file__).resolve().parents[1] / "build" / "fmus"
    build_all(out)
    return out
