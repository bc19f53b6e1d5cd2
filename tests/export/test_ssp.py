"""The SSP package (cosim export --ssp --fuse sensors,swingup,cascade,supervisor).

Three engines run the same package: our master (reading it back, `cosim run OUT.ssp`),
OSP libcosim (`CosimExecution.from_ssp_file`) and `fmpy.ssp.simulate_ssp`. libcosim steps
as our ``coupling = "jacobi"`` (cosim.interop), so the two agree to rounding (its step
sizes t_{k+1} - t_k are 1 ulp off 1 ms from k = 8 on); fmpy's SSP engine starts every
connector at 0 and skips the exchange in initialization mode, so its first step runs the
plant with tau = 0 and the controller with q = 0: the test shows that this is the whole
difference, and that the loop still swings up and balances.
"""

from __future__ import annotations

import zipfile

import numpy as np
import pytest
from lxml import etree

from cosim.export import ExportError
from cosim.export import ssp as ssp_mod
from cosim.export.ssp import NS, build_ssp, fmpy_parameter_set, load_ssp, schema
from cosim.master import simulate
from cosim.scenario import load_scenario, resolve

from .conftest import CONTROLLERS


@pytest.fixture(scope="module")
def ours_jacobi(ssp_fused):
    """Our master on the package read back, Jacobi coupling."""
    return simulate(resolve(load_ssp(ssp_fused)), coupling="jacobi")


def _balanced(time, q8, phase):
    """Swing-up, switch, stabilization through both pulses: (switch time, max |q8| deg)."""
    t_switch = time[np.argmax(phase > 0.5)]
    after = time > t_switch + 0.2
    return t_switch, float(np.degrees(np.max(np.abs(q8[after]))))


def test_every_file_validates_against_the_ssp_schemas(ssp_fused):
    with zipfile.ZipFile(ssp_fused) as zf:
        names = zf.namelist()
        ssd = etree.fromstring(zf.read("SystemStructure.ssd"))
        ssvs = {n: etree.fromstring(zf.read(n)) for n in names if n.endswith(".ssv")}
    assert schema("SystemStructureDescription.xsd").validate(ssd)
    assert ssvs and all(schema("SystemStructureParameterValues.xsd").validate(v)
                        for v in ssvs.values())
    comps = {c.get("name"): c for c in ssd.findall("ssd:System/ssd:Elements/ssd:Component", NS)}
    assert list(comps) == ["plant", "controller", "disturbance"]
    for c in comps.values():
        assert c.get("source") in names  # the FMUs under resources/
        binding = c.find("ssd:ParameterBindings/ssd:ParameterBinding", NS)
        assert binding.get("source") == f"resources/{c.get('name')}.ssv"
    q1 = comps["plant"].find("ssd:Connectors/ssd:Connector[@name='q[1]']", NS)
    assert q1.get("kind") == "output" and q1.find("ssc:Real", NS).get("unit") == "rad"
    tau = comps["controller"].find("ssd:Connectors/ssd:Connector[@name='supervisor.tau[1]']", NS)
    assert tau.find("ssc:Real", NS).get("unit") == "N.m"
    units = {u.get("name") for u in ssd.findall("ssd:Units/ssc:Unit", NS)}
    assert {"rad", "rad/s", "N.m", "N"} <= units
    conns = ssd.findall("ssd:System/ssd:Connections/ssd:Connection", NS)
    assert len(conns) == 9 + 9 + 7 + 2  # q, qd -> controller; tau -> plant; F_ext -> plant
    de = ssd.find("ssd:DefaultExperiment", NS)
    assert float(de.get("stopTime")) == 10.0
    assert float(de.find(".//osp:FixedStepAlgorithm", NS).get("baseStepSize")) == 0.001
    # parameter values: the scenario's where it sets them, the FMU's start values otherwise
    dist = {p.get("name"): float(p.find("ssv:Real", NS).get("value"))
            for p in ssvs["resources/disturbance.ssv"].findall("ssv:Parameters/ssv:Parameter", NS)}
    assert dist["t_start[1]"] == 5.0 and dist["t_start[2]"] == 8.0 and dist["F_y[2]"] == 0.1
    plant = {p.get("name"): p.find("ssv:Real", NS).get("value")
             for p in ssvs["resources/plant.ssv"].findall("ssv:Parameters/ssv:Parameter", NS)}
    assert float(plant["m[9]"]) == 0.186075  # Table A.2, the FMU's default


def test_read_back_runs_like_the_system_it_came_from(ssp_fused, resolved, fused_controller,
                                                    ours_jacobi):
    """`cosim run OUT.ssp`: the SSP reader gives our Scenario; its Jacobi run is the Jacobi run
    of the scenario with the controllers fused, bit for bit."""
    from cosim.export.system import fused_system

    s = load_ssp(ssp_fused)
    assert list(s.fmus) == ["plant", "controller", "disturbance"]
    assert s.stop_time == 10.0 and s.step_size == 0.001
    assert ("controller", "swingup.q_d[1]") in [r for r, _ in s.record]
    assert load_scenario(ssp_fused).fmus.keys() == s.fmus.keys()  # the loader's hook
    direct = simulate(resolve(fused_system(resolved.scenario, fused_controller, CONTROLLERS),
                              fmu_dir=resolved.fmu_paths["plant"].parent), coupling="jacobi")
    assert direct.names == ours_jacobi.names
    np.testing.assert_array_equal(direct.values, ours_jacobi.values)


def test_cosim_run_of_the_ssp(ssp_fused, ours_jacobi, tmp_path, capsys):
    import json

    from cosim.cli import main
    from cosim.results import read_csv

    out = tmp_path / "run"
    rc = main(["run", str(ssp_fused), "--coupling", "jacobi", "--allow-jacobi-delay", "--out", str(out),
               "--no-plots",
               "--json", "--stop-time", "3.0"])
    assert rc == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics  # the scenario's metrics travelled in the package
    time, series, units = read_csv(out / "timeseries.csv")
    assert len(time) == 3001 and units["plant.q[8]"] == "rad"
    # the same run; timeseries.csv keeps 12 significant digits
    np.testing.assert_allclose(series["plant.q[8]"], ours_jacobi.get("plant.q[8]")[:3001],
                               rtol=1e-11, atol=1e-14)


def test_libcosim_runs_the_package_and_reproduces_our_jacobi_run(ssp_fused, ours_jacobi):
    pytest.importorskip("libcosimpy.CosimExecution")
    from cosim.interop import compare_results

    lc = ssp_mod.run_libcosim_ssp(ssp_fused)
    cmp = compare_results(ours_jacobi, lc)
    assert cmp["rows"] == 10001
    assert cmp["max_abs_diff"] < 1e-9, cmp
    t_switch, q8_max = _balanced(lc.time, lc.get("plant.q[8]"),
                                 lc.get("controller.supervisor.phase"))
    assert 2.0 < t_switch < 3.0 and q8_max < 3.5
    assert lc.get("controller.supervisor.phase")[-1] == 2.0


def test_fmpy_simulate_ssp_runs_the_package_from_zero_connectors(ssp_fused, ours_jacobi,
                                                                 resolved):
    from fmpy import simulate_fmu
    from fmpy.ssp.simulation import simulate_ssp

    res = simulate_ssp(str(ssp_fused), stop_time=10.0, step_size=0.001,
                       parameter_set=fmpy_parameter_set(ssp_fused))
    # fmpy records, at "time" t_k, the values read after the step t_k -> t_k + h
    q8 = res["plant.q[8]"]
    t_switch, q8_max = _balanced(res["time"], q8, res["controller.supervisor.phase"])
    assert 2.0 < t_switch < 3.0 and q8_max < 3.5
    assert res["controller.supervisor.phase"][-1] == 2.0
    # the difference: fmpy's first step runs the plant with tau = 0 (connectors start at 0,
    # no exchange in initialization mode). Row 0 is exactly the plant stepped alone with
    # zero torque; our run applies the controller's consistent initial torque instead.
    alone = simulate_fmu(str(resolved.fmu_paths["plant"]), stop_time=0.001, step_size=0.001,
                         output_interval=0.001, output=["q[8]", "qd[2]"])
    assert res["plant.qd[2]"][0] == alone["qd[2]"][1]
    assert res["plant.q[8]"][0] == alone["q[8]"][1]
    ours_qd2 = ours_jacobi.get("plant.qd[2]")[1]
    assert abs(res["plant.qd[2]"][0] - ours_qd2) > 1e-3  # rad/s after 1 ms
    n = min(len(q8), len(ours_jacobi.time) - 1)
    assert np.max(np.abs(q8[:n] - ours_jacobi.get("plant.q[8]")[1:n + 1])) > 1e-3


def test_invalid_package_is_never_written(resolved, tmp_path, monkeypatch):
    real = ssp_mod.system_structure

    def broken(*a, **k):
        root = real(*a, **k)
        root.set("version", "one")  # against the schema's pattern 1[.][0-9]+
        return root

    monkeypatch.setattr(ssp_mod, "system_structure", broken)
    out = tmp_path / "bad.ssp"
    with pytest.raises(ExportError, match="does not validate against the SSP 1.0 schema"):
        build_ssp(resolved, out)
    assert list(tmp_path.iterdir()) == []


def test_bad_ssp_output_and_fuse(resolved, tmp_path):
    foreign = tmp_path / "x.ssp"
    foreign.write_bytes(b"PK not ours")
    with pytest.raises(ExportError, match="exists and is not an export of cosim"):
        build_ssp(resolved, foreign)
    assert foreign.read_bytes() == b"PK not ours"
    with pytest.raises(ExportError, match="at least two components"):
        build_ssp(resolved, tmp_path / "y.ssp", fuse=["sensors"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.ssp"]


def test_package_of_the_separate_fmus_reads_back_as_the_same_scenario(resolved, master_gs,
                                                                       tmp_path):
    """Without --fuse: the six components, every connection, the scenario's parameters; read
    back, the master runs it exactly as the original (Gauss-Seidel, first 0.5 s)."""
    import dataclasses

    out = build_ssp(resolved, tmp_path / "separate.ssp")
    s = load_ssp(out)
    orig = resolved.scenario
    assert list(s.fmus) == list(orig.fmus)
    assert [(c.src, c.dst) for c in s.connections] == [(c.src, c.dst) for c in orig.connections]
    for name, spec in orig.fmus.items():
        for p, v in spec.parameters.items():
            assert s.fmus[name].parameters[p] == v
    assert [r for r, _ in s.record] == [r for r, _ in orig.record]
    assert s.metrics == orig.metrics
    res = simulate(resolve(dataclasses.replace(s, stop_time=0.5)))
    for n in res.names:
        np.testing.assert_array_equal(res.get(n), master_gs.get(n)[:501], err_msg=n)


def test_an_ssp_without_our_annotation_reads_with_defaults(resolved, master_gs, tmp_path):
    """Another tool's SSP (no org.sip-cosim.scenario annotation, inline parameter values):
    components, connections, parameters and the step come from the SSP itself."""
    src = build_ssp(resolved, tmp_path / "ours.ssp")
    with zipfile.ZipFile(src) as zf:
        files = {n: zf.read(n) for n in zf.namelist()}
    ssd = etree.fromstring(files["SystemStructure.ssd"])
    ann = ssd.find("ssd:Annotations", NS)
    ssd.remove(ann)
    # the disturbance's parameters inline instead of in a .ssv file
    comp = ssd.find("ssd:System/ssd:Elements/ssd:Component[@name='disturbance']", NS)
    binding = comp.find("ssd:ParameterBindings/ssd:ParameterBinding", NS)
    ssv = etree.fromstring(files.pop(binding.get("source")))
    del binding.attrib["source"]
    etree.SubElement(binding, f"{{{NS['ssd']}}}ParameterValues").append(ssv)
    files["SystemStructure.ssd"] = etree.tostring(ssd)
    foreign = tmp_path / "foreign.ssp"
    with zipfile.ZipFile(foreign, "w") as zf:
        for n, b in files.items():
            zf.writestr(n, b)
    s = load_ssp(foreign)
    assert s.coupling == "gauss-seidel" and s.step_size == 0.001 and s.stop_time == 10.0
    assert s.record == [] and s.metrics == {}
    assert s.fmus["disturbance"].parameters["t_start[2]"] == 8.0
    import dataclasses

    res = simulate(resolve(dataclasses.replace(s, stop_time=0.2)))  # records every output
    np.testing.assert_array_equal(res.get("plant.q[8]"), master_gs.get("plant.q[8]")[:201])


def test_fused_ssp_takes_the_other_fmus_from_the_given_folder(resolved, fused_controller,
                                                              tmp_path, monkeypatch):
    """`--fmu-dir`: the package is built from the FMUs the scenario was resolved with, not
    from its fmu_dir relative to the working directory."""
    monkeypatch.chdir(tmp_path)  # no build/fmus here
    out = build_ssp(resolved, tmp_path / "x.ssp", fuse=CONTROLLERS,
                    fused_fmu=fused_controller)
    with zipfile.ZipFile(out) as zf:
        assert "resources/SphericalPendulumRobot.fmu" in zf.namelist()
