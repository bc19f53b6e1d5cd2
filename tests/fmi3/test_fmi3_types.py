"""Boolean and Integer variables in FMI 3 (Boolean / Int32), ahead of the component contract
that declares them: a Supervisor whose on/off signals are declared Boolean and whose phase is
an Integer (in its FMI 2 variable table, as the contract will write it) is rendered to FMI 3
(schema-valid), compiled from its shipped sources with the generated fmi3_variables.h, and run
through fmi3Set/GetBoolean and fmi3GetInt32: the same numbers as the FMI 2 FMU with Reals."""

from __future__ import annotations

import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from fmu_build.model_description3 import fmi3_model_description, fmi3_variables_c

# the FMI 2 table with types: (name, new type element)
TYPED = {"finished": "<Boolean start=\"false\"/>", "enable": "<Boolean/>", "phase": "<Integer/>"}


def _typed_fmi2_xml(xml: str, token: str) -> str:
    for name, element in TYPED.items():
        pat = re.compile(rf'(<ScalarVariable name="{re.escape(name)}"[^>]*?)variability="continuous"')
        xml = pat.sub(r'\1variability="discrete"', xml)  # FMI 3: Booleans are discrete
        xml = re.sub(rf'(<ScalarVariable name="{re.escape(name)}"[^>]*>\s*)<Real[^>]*/>',
                     lambda m: m.group(1) + element, xml)
    return re.sub(r'guid="[^"]*"', f'guid="{token}"', xml)


@pytest.fixture(scope="module")
def typed_fmu(fmu2, fmu3, tmp_path_factory):
    """The FMI 3 Supervisor rebuilt with Boolean/Integer declarations (an unzipped folder)."""
    from fmu_build.compile import compile_shared_library, find_compiler

    p2, p3 = fmu2("Supervisor"), fmu3("Supervisor")
    d = Path(extract(str(p3), unzipdir=str(tmp_path_factory.mktemp("typed"))))
    token = read_model_description(str(p3)).guid
    xml2 = _typed_fmi2_xml(zipfile.ZipFile(p2).read("modelDescription.xml").decode(), token)
    (d / "modelDescription.xml").write_text(fmi3_model_description(xml2))
    (d / "sources" / "fmi3_variables.h").write_text(fmi3_variables_c(xml2))
    build = (d / "sources" / "buildDescription.xml").read_text()
    c_files = re.findall(r'SourceFile name="([^"]+)"', build)
    so = next((d / "binaries").glob("*/Supervisor.so"))
    so.unlink()
    compile_shared_library(find_compiler(), d / "sources", c_files, so, "-O1")
    return d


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
                       + [v2[f"tau_cart[{i}]"] for i in range(1, 8)] + [v2["finished"]],
                       q + su + cart + [1.0 if done else 0.0])
            assert f3.getBoolean([v3["finished"]]) == [done]
            f3.doStep(t, 1e-3)
            f2.doStep(t, 1e-3)
            tau3 = f3.getFloat64([v3["tau"]], 7)
            tau2 = f2.getReal([v2[f"tau[{i}]"] for i in range(1, 8)])
            assert tau3 == tau2
            (enable,), (phase,) = f3.getBoolean([v3["enable"]]), f3.getInt32([v3["phase"]])
            enable2, phase2 = f2.getReal([v2["enable"], v2["phase"]])
            assert enable == (enable2 != 0.0) and phase == int(phase2) and phase2 == int(phase2)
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
