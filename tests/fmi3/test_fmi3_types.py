"""Boolean and Integer variables in FMI 3 (Boolean / Int32): the Supervisor declares its on/off
signals Boolean and its phase an Integer (the component contract); its FMI 3 FMU renders them
as Boolean and Int32 (schema-valid) and serves them through fmi3Set/GetBoolean and fmi3GetInt32
with the same numbers as the FMI 2 FMU's fmi2Set/GetBoolean and fmi2GetInteger."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave


@pytest.fixture(scope="module")
def typed_fmu(fmu3, tmp_path_factory):
    """The shipped FMI 3 Supervisor, unzipped."""
    return Path(extract(str(fmu3("Supervisor")), unzipdir=str(tmp_path_factory.mktemp("typed"))))


def test_boolean_and_integer_render_as_fmi3_boolean_and_int32(typed_fmu):
    from lxml import etree
    import fmpy

    xsd = Path(fmpy.__file__).parent / "schema" / "fmi3" / "fmi3ModelDescription.xsd"
    doc = etree.parse(str(typed_fmu / "modelDescription.xml"))
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    assert schema.validate(doc), schema.error_log
    md = read_model_description(str(typed_fmu))
    types = {v.name: v.type for v in md.modelVariables}
    assert (types["finished"], types["enable"], types["phase"]) == ("Boolean", "Boolean", "Int32")
    assert types["q_meas"] == "Float64"
    header = (typed_fmu / "sources" / "fmi3_variables.h").read_text()
    assert '2, 1u, 4u, "finished"' in header and '1, 1u, 36u, "phase"' in header


def test_boolean_and_int32_getters_and_setters_give_the_fmi2_numbers(typed_fmu, fmu2):
    md3 = read_model_description(str(typed_fmu))
    v3 = {v.name: v.valueReference for v in md3.modelVariables}
    f3 = FMU3Slave(guid=md3.guid, unzipDirectory=str(typed_fmu), modelIdentifier="Supervisor",
                   instanceName="typed")
    p2 = fmu2("Supervisor")
    d2 = extract(str(p2))
    md2 = read_model_description(d2)
    v2 = {v.name: v.valueReference for v in md2.modelVariables}
    types2 = {v.name: v.type for v in md2.modelVariables}
    assert (types2["finished"], types2["enable"], types2["phase"]) == ("Boolean", "Boolean", "Integer")
    f2 = FMU2Slave(guid=md2.guid, unzipDirectory=d2, modelIdentifier="Supervisor", instanceName="r")
    f3.instantiate()
    f3.enterInitializationMode(startTime=0.0)
    f3.exitInitializationMode()
    f2.instantiate()
    f2.setupExperiment(startTime=0.0)
    f2.enterInitializationMode()
    f2.exitInitializationMode()
    q0 = [float(x) for x in md3.modelVariables[[v.name for v in md3.modelVariables].index("q_meas")].start.split()]
    rng = np.random.default_rng(3)
    phases, enables = set(), set()
    try:
        for k in range(400):
            t = k * 1e-3
            q = list(q0)
            q[7], q[8] = 1e-3 * np.sin(40 * t), 1e-3 * np.cos(40 * t)  # pendulum near upright
            su, cart = list(rng.normal(size=7)), list(rng.normal(size=7))
            done = k >= 100
            f3.setFloat64([v3["q_meas"], v3["tau_su"], v3["tau_cart"]], q + su + cart)
            f3.setBoolean([v3["finished"]], [done])
            f2.setReal([v2[f"q_meas[{i}]"] for i in range(1, 10)] + [v2[f"tau_su[{i}]"] for i in range(1, 8)]
                       + [v2[f"tau_cart[{i}]"] for i in range(1, 8)], q + su + cart)
            f2.setBoolean([v2["finished"]], [done])
            assert f3.getBoolean([v3["finished"]]) == [done]
            f3.doStep(t, 1e-3)
            f2.doStep(t, 1e-3)
            tau3 = f3.getFloat64([v3["tau"]], 7)
            tau2 = f2.getReal([v2[f"tau[{i}]"] for i in range(1, 8)])
            assert tau3 == tau2
            (enable,), (phase,) = f3.getBoolean([v3["enable"]]), f3.getInt32([v3["phase"]])
            (enable2,), (phase2,) = f2.getBoolean([v2["enable"]]), f2.getInteger([v2["phase"]])
            assert enable == enable2 and phase == phase2
            phases.add(phase)
            enables.add(enable)
        # the Booleans and the Integer took every value: switch, fade, cascade
        assert phases == {0, 1, 2} and enables == {False, True}
        # a Float64 call on a Boolean is refused with a message naming both types
        with pytest.raises(Exception):
            f3.getFloat64([v3["enable"]])
    finally:
        f3.freeInstance()
        f2.freeInstance()
    shutil.rmtree(d2, ignore_errors=True)
