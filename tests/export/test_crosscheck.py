"""`cosim export --cross-check DIR` (issue 21, item 3): the FMI Cross-Check vendor layout and
the FMI-LS-REF references inside the FMUs, checked by fmpy's own tools:
``fmpy.cross_check.validate_vendor_repo.validate_repo`` (no problem) and fmpy's cross-check
run (``fmpy.cross_check.cross_check.cross_check``: ``simulate_fmu`` of every exported FMU
with its ``_in.csv`` and ``_ref.opt``) with 0 % of the samples outside the band (the rules
allow 10 %)."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from cosim.export.crosscheck import (CONTROLLER_SLOTS, FUSED_NAME, LS_REF, PLANTS,
                                     controller_references, export_cross_check)

from .conftest import FMU_DIR, SCENARIO

VERSION = "0.1.0-test"
EXPECTED = ({("cs", m) for m in PLANTS} | {("me", m) for m in PLANTS}
            | {("cs", m) for m in CONTROLLER_SLOTS} | {("cs", FUSED_NAME)})


@pytest.fixture(scope="module")
def xc(tmp_path_factory, fused_loop) -> Path:
    """The vendor layout of every project FMU and the fused loop (the session's fused FMU of
    the default scenario, so nothing is compiled twice)."""
    from fmu_catalog.build import build_all

    build_all(FMU_DIR)  # no-op when current
    out = tmp_path_factory.mktemp("xc") / "repo"
    export_cross_check(out, FMU_DIR, version=VERSION, fused_fmu=fused_loop)
    return out


def test_every_catalog_fmu_gets_a_cross_check_folder():
    """A new FMU of the catalog must be given its slot (and its scenario) here, or the export
    would silently leave it without a reference result."""
    from fmu_catalog import FMU_NAMES

    from cosim.export.crosscheck import OWN_SCENARIO
    from cosim.scenario import load_scenario

    assert set(FMU_NAMES) == set(PLANTS) | set(CONTROLLER_SLOTS)
    for model, scenario in OWN_SCENARIO.items():  # the scenario plugs that FMU into that slot
        fmus = load_scenario(scenario).fmus
        assert Path(fmus[CONTROLLER_SLOTS[model]].file).name == f"{model}.fmu", (model, scenario)
    default = load_scenario(SCENARIO).fmus  # the others run in their slot of the default scenario
    for model in set(CONTROLLER_SLOTS) - set(OWN_SCENARIO):
        assert CONTROLLER_SLOTS[model] in default, model


def _model_dirs(xc: Path) -> dict[tuple[str, str], Path]:
    base = xc / "fmus" / "2.0"
    return {(kind, d.name): d for kind in ("cs", "me") if (base / kind).is_dir()
            for d in (base / kind / "linux64" / "sip-cosim" / VERSION).iterdir()}


def test_layout_has_every_fmu_with_its_files(xc):
    dirs = _model_dirs(xc)
    assert set(dirs) == EXPECTED  # plants CS + ME, 6 controllers CS, the fused loop CS
    for (kind, m), d in dirs.items():
        files = {p.name for p in d.iterdir()}
        need = {f"{m}.fmu", f"{m}_ref.csv", f"{m}_ref.opt", f"{m}_cc.sh", "ReadMe.txt"}
        if m != "Disturbance" and m != FUSED_NAME:  # every other FMU has inputs
            need.add(f"{m}_in.csv")
        assert need <= files, (kind, m)
        for p in d.iterdir():  # the rules' size limits: FMU 10 MB, other files 1 MB
            assert p.stat().st_size <= (10e6 if p.suffix == ".fmu" else 1e6), p
        header = (d / f"{m}_ref.csv").read_text().splitlines()[0].split(",")
        assert header[0] == '"time"' and 1 <= len(header) - 1 <= 10


def test_validate_vendor_repo_reports_no_problem(xc):
    from fmpy.cross_check.validate_vendor_repo import validate_repo

    fmu_count, result_count, problems = validate_repo(str(xc))
    assert problems == []
    assert fmu_count == len(EXPECTED)


def test_references_are_inside_the_fmus_per_fmi_ls_ref(xc):
    for (kind, m), d in _model_dirs(xc).items():
        with zipfile.ZipFile(d / f"{m}.fmu") as zf:
            names = set(zf.namelist())
            base = f"extra/{LS_REF}/"
            man = etree.fromstring(zf.read(base + "fmi-ls-manifest.xml"))
            ns = "{http://fmi-standard.org/fmi-ls-manifest}"
            assert man.tag == "fmiReferences"
            assert man.get(ns + "fmi-ls-name") == LS_REF
            assert man.get(ns + "fmi-ls-version") == "1.0.0-alpha.1"
            assert man.get(ns + "fmi-ls-description")
            (rel,) = man.findall("Related")
            assert rel.get("role") == "experiment/validation"
            exp = etree.fromstring(zf.read(base + rel.get("source")))
            (te,) = exp.findall("{*}TransientExperiment")
            refs = [e.get("source") for e in te if e.tag.endswith(("Stimuli", "References"))]
            assert all(base + r in names for r in refs)
            # the embedded reference is the one beside the FMU
            assert zf.read(base + f"{m}_ref.csv") == (d / f"{m}_ref.csv").read_bytes()
            opt = dict(line.split(",") for line in (d / f"{m}_ref.opt").read_text().split())
            assert float(te.get("stopTime")) == float(opt["StopTime"])
            if m == FUSED_NAME:
                continue
            # everything else is the built FMU as it is (the GUID and binaries untouched)
            with zipfile.ZipFile(FMU_DIR / f"{m}.fmu") as orig:
                assert {n for n in names if not n.startswith("extra/")} == set(orig.namelist())
                for n in orig.namelist():
                    assert zf.read(n) == orig.read(n), (m, n)


def _simulate(options):
    """fmpy's cross-check simulation (fmpy/cross_check/__main__.py), with the interface of the
    folder: fmpy's own default would run every FMU that has both as Co-Simulation."""
    import fmpy
    from fmpy.util import read_csv

    inp = read_csv(options["input_filename"]) if "input_filename" in options else None
    return fmpy.simulate_fmu(options["fmu_filename"], validate=False,
                             step_size=options["step_size"], stop_time=options["stop_time"],
                             input=inp, output=options["output_variable_names"],
                             fmi_type={"cs": "CoSimulation", "me": "ModelExchange"}[options["fmi_type"]])


# the default run cross-checks these (a plant in both interfaces, a time-varying controller,
# the fused loop); `pytest -m slow` all of them
QUICK = {"SphericalPendulumRobot", "SwingUpLQR", FUSED_NAME}


def test_fmpy_cross_check_passes_a_plant_a_controller_and_the_fused_loop(xc, tmp_path,
                                                                         monkeypatch):
    wanted = {k for k in EXPECTED if k[1] in QUICK}
    _cross_check(xc / "quick", xc, tmp_path, monkeypatch, wanted)


@pytest.mark.slow
def test_fmpy_cross_check_passes_every_fmu_with_no_sample_outside_the_band(xc, tmp_path,
                                                                           monkeypatch):
    _cross_check(xc / "results", xc, tmp_path, monkeypatch, EXPECTED)
    # and validate_vendor_repo accepts the results (their _out.csv against the references)
    from fmpy.cross_check.validate_vendor_repo import validate_repo

    fmu_count, result_count, problems = validate_repo(str(xc))
    assert (fmu_count, result_count, problems) == (len(EXPECTED), len(EXPECTED), [])


def _cross_check(results, xc, tmp_path, monkeypatch, wanted):
    import fmpy
    import fmpy.cross_check.cross_check as fmpy_cc
    from fmpy.cross_check.cross_check import cross_check
    from fmpy.util import read_csv, read_ref_opt_file, validate_result

    rel_out = {}
    deviation = {}

    def simulate(options):
        res = _simulate(options)
        root = Path(options["fmu_filename"]).parent
        m = options["model_name"]
        ref = read_csv(root / f"{m}_ref.csv")
        opts = read_ref_opt_file(root / f"{m}_ref.opt")
        assert res["time"][-1] >= opts["StopTime"] - 1e-9
        key = (options["fmi_type"], m)
        rel_out[key] = validate_result(res, ref)
        deviation[key] = max(np.max(np.abs(np.interp(ref["time"], res["time"], res[n]) - ref[n]))
                             for n in ref.dtype.names[1:])
        return res

    # its result.png needs plotly's image export (kaleido), not installed: no plots
    monkeypatch.setattr(fmpy_cc, "plot_result", lambda *a, **k: None)
    cross_check(fmus_dir=str(xc / "fmus"), report=str(tmp_path / "report.html"),
                result_dir=str(results), simulate=simulate, tool_name="FMPy",
                tool_version=fmpy.__version__, readme=None,
                skip=lambda o: (o["fmi_type"], o["model_name"]) not in wanted)
    assert set(rel_out) == wanted
    assert {k: v for k, v in rel_out.items() if v != 0} == {}  # 0 % outside the band
    # the same run replays the controllers and the Co-Simulation plants to round-off; the
    # plants' Model Exchange (fmpy's CVode) against our RK4 differs, within the band
    exact = {k: v for k, v in deviation.items() if k[0] == "cs" and k[1] not in
             ("Disturbance", FUSED_NAME)}
    assert max(exact.values()) < 1e-9, exact
    passed = [p for p in results.rglob("passed")]
    assert len(passed) == len(wanted)


def test_controller_replay_reproduces_the_loop_bit_for_bit():
    """The references of the controllers come from replaying each FMU alone on the inputs
    the master fed it in the default scenario: read before each step, the replay's outputs
    are the loop's exactly; after each step (what the reference holds) they are the held
    sample, shifted by one step for a controller whose outputs do not depend on time."""
    refs = controller_references(FMU_DIR, ["Supervisor", "SwingUpLQR"], SCENARIO)
    for m, ref in refs.items():
        for n in ref.outputs:
            assert np.array_equal(ref.replay_before[n], ref.loop_outputs[n]), (m, n)
    sup = refs["Supervisor"]
    for n in sup.outputs:
        assert np.array_equal(sup.outputs[n][1:], sup.loop_outputs[n][:-1]), n
    # the TVLQR's law is time-varying: its output after the step is its law at t_k+1 with
    # the inputs of t_k, neither the loop's value at t_k nor at t_k+1
    su = refs["SwingUpLQR"]
    d = np.abs(su.outputs["tau[1]"][1:] - su.loop_outputs["tau[1]"][:-1])
    assert d.max() > 1e-3


def test_cli_refuses_a_non_empty_folder_and_a_missing_scenario(tmp_path, capsys):
    from cosim.cli import main

    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "keep.txt").write_text("mine")
    assert main(["export", "--cross-check", str(tmp_path / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (f"cosim export: {tmp_path / 'x'}: exists and is not an empty folder; "
                       "the cross-check layout is written into a new folder")
    assert (tmp_path / "x" / "keep.txt").read_text() == "mine"
    assert main(["export", "--fmu", str(tmp_path / "a.fmu")]) == 2
    assert capsys.readouterr().err.strip() == (
        "cosim export: a scenario is required with --fmu and --ssp (see `cosim list`)")
    assert main(["export", "--cross-check", str(tmp_path / "y"), "--only", "plant"]) == 2
    assert capsys.readouterr().err.strip() == (
        "cosim export: --cross-check writes every project FMU; drop --only and --fuse")
    assert not os.path.exists(tmp_path / "y")


FMU3_DIR = FMU_DIR.parent / "fmus3"


@pytest.fixture(scope="module")
def xc3(tmp_path_factory) -> Path:
    """`cosim export --cross-check DIR --fmi 3` for a plant and a controller: the FMI 3.0
    builds carry the same references."""
    from fmu_catalog.build import build_all

    build_all(FMU_DIR, names=["SphericalPendulumRobot", "Disturbance"])
    build_all(FMU3_DIR, names=["SphericalPendulumRobot", "Disturbance"], fmi_version=3)
    out = tmp_path_factory.mktemp("xc3") / "repo"
    export_cross_check(out, FMU_DIR, version=VERSION, fused=False, fmu_dir3=FMU3_DIR,
                       models=["SphericalPendulumRobot", "Disturbance"])
    return out


def _as_scalars(res, names):
    """fmpy's FMI 3.0 result (arrays as fields of shape (n,)) with the CSV's element names."""
    cols = {"time": res["time"]}
    for n in names:
        base, _, i = n.partition("[")
        a = res[base]
        cols[n] = a[:, int(i[:-1]) - 1] if i else a
    return np.array(list(zip(*cols.values())), dtype=[(n, float) for n in cols])


def test_fmi3_builds_carry_the_same_references_and_fmpy_reproduces_them(xc3):
    import fmpy
    from fmpy.cross_check.validate_vendor_repo import validate_repo
    from fmpy.util import read_csv, validate_result

    base = xc3 / "fmus" / "3.0"
    dirs = {(k, d.name): d for k in ("cs", "me") if (base / k).is_dir()
            for d in (base / k / "x86_64-linux" / "sip-cosim" / VERSION).iterdir()}
    assert set(dirs) == {("cs", "SphericalPendulumRobot"), ("me", "SphericalPendulumRobot"),
                         ("cs", "Disturbance")}
    # validate_repo counts the 3.0 folders too but validates only 1.0 and 2.0 (the rules')
    assert validate_repo(str(xc3)) == (6, 0, [])
    for (kind, m), d in dirs.items():
        two = xc3 / "fmus" / "2.0" / kind / "linux64" / "sip-cosim" / VERSION / m
        assert (d / f"{m}_ref.csv").read_bytes() == (two / f"{m}_ref.csv").read_bytes()
        with zipfile.ZipFile(d / f"{m}.fmu") as zf:
            assert etree.fromstring(zf.read("modelDescription.xml")).get("fmiVersion") == "3.0"
            assert zf.read(f"extra/{LS_REF}/{m}_ref.csv") == (d / f"{m}_ref.csv").read_bytes()
        ref = read_csv(d / f"{m}_ref.csv")
        names = list(ref.dtype.names[1:])
        stop = float(ref["time"][-1])
        res = fmpy.simulate_fmu(str(d / f"{m}.fmu"), stop_time=stop, step_size=1e-3,
                                fmi_type={"cs": "CoSimulation", "me": "ModelExchange"}[kind],
                                output=sorted({n.partition("[")[0] for n in names}))
        res = _as_scalars(res, names)
        assert validate_result(res, ref) == 0, (kind, m)
        if kind == "cs" and m != "Disturbance":  # FMI 3.0 = FMI 2.0 bit for bit, at 1 ms
            for n in names:
                np.testing.assert_allclose(res[n], ref[n], rtol=0, atol=1e-9)
