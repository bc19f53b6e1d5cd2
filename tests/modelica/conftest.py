import pytest

from sip_plants import from_modelica as fm

# every continuous model of the package: the plants (FMU name -> class) and the experiment's plant
CONTINUOUS = dict(fm.MODELS) | {"ElasticExperimentPlant": "SIPCosim.Examples.ElasticExperimentPlant"}


@pytest.fixture(scope="session")
def pymoca_models():
    """Every continuous model of modelica/SIPCosim translated once by pymoca: name -> pymoca
    model, or the ModelicaError with pymoca's message (raised by the test that needs it)."""
    out = {}
    for name, cls in CONTINUOUS.items():
        try:
            out[name] = fm.translate(cls)
        except fm.ModelicaError as e:
            out[name] = e
    return out
