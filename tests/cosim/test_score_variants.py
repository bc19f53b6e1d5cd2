"""The shipped score variants of cosim/score/variants.toml (docs/score.md "Variants"): a
component swap scored through the protocol is the same loop as `cosim run` of its scenario
(phase metrics equal), the file's bad input is named (file, key, expected value), and the
README leaderboard lists every shipped variant (generated from the committed summaries)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cosim.score import ScoreError, shipped_variants
from cosim.score.protocol import HERE, VARIANTS_FILE

ROOT = Path(__file__).resolve().parents[2]
FMUS = ROOT / "build" / "fmus"

# the shipped protocol's base, nominal settings and success criterion, the nominal level only
# and 3.2 s runs: after the thesis's switch (2.317 s) and the fast swing-up's (0.703 s)
TINY = """
protocol_version = "test-variants"
base = "thesis-stabilization"
stop_time = 3.2
balance_tolerance_deg = 5.0
nominal = { "disturbance.F_x[1..2]" = [0.0, 0.0], "disturbance.F_y[1..2]" = [0.0, 0.0], "disturbance.t_start[1..2]" = [3.5, 9.0], "disturbance.duration[1..2]" = [0.05, 0.05] }
[axes.push_px]
unit = "N s"
direction = "+x"
set = { "disturbance.F_x[1]" = 20.0 }
levels = [0.0, 0.004]
"""
NOMINAL_DISTURBANCE = ('[fmus.disturbance]\nparameters = { "F_x[1..2]" = [0.0, 0.0], '
                       '"F_y[1..2]" = [0.0, 0.0], "t_start[1..2]" = [3.5, 9.0], '
                       '"duration[1..2]" = [0.05, 0.05] }\n')
PHASE_METRICS = ("switch_time_s", "handed_over", "balanced", "within_limits", "diverged",
                 "max_pendulum_deflection_deg", "final_pendulum_deflection_deg",
                 "final_tool_position_error_mm")


def test_shipped_variants_listed_with_their_swaps():
    by = {v.name: v for v in shipped_variants()}
    assert list(by)[:3] == ["thesis", "experiment-gains", "sr-inverse"]
    h = by["cost-to-go-handover"]
    assert h.base == str(HERE / "variants" / "cost-to-go-handover.toml") and not h.files
    c = by["sr-inverse+cost-to-go"]
    assert c.base == h.base and c.parameters == by["sr-inverse"].parameters
    assert by["fast-swingup"].files == {"swingup": "SwingUpLQRFast.fmu"}
    assert by["smooth-swingup"].files == {"swingup": "SwingUpLQRSmooth.fmu"}
    assert all(v.description for v in by.values())


@pytest.mark.parametrize("entry, key, expected", [
    ('name = "x"\nscenarios = "a.toml"', "variants[1].scenarios", "scenario"),
    ('name = "x"\nscenario = "nope/missing.toml"', "variants[1].scenario", "scenario file"),
    ('name = "x"\nfiles = { swingup = "SwingUpLQRFast" }', "variants[1].files", "File.fmu"),
    ('name = "x.fmu"', "variants[1].name", "not ending in .fmu"),
    ('description = "no name"', "variants[1].name", "a string"),
    ('name = "x"\nparameters = 3', "variants[1].parameters", "<fmu>.<parameter>"),
])
def test_bad_variant_entry_named(tmp_path, entry, key, expected):
    p = tmp_path / "variants.toml"
    p.write_text("[[variants]]\n" + entry + "\n")
    with pytest.raises(ScoreError) as e:
        shipped_variants(p)
    assert e.value.file == str(p) and e.value.key == key
    assert expected in str(e.value.expected) + str(e.value.hint)


def test_duplicate_variant_name_named(tmp_path):
    p = tmp_path / "variants.toml"
    p.write_text('[[variants]]\nname = "a"\n[[variants]]\nname = "a"\n')
    with pytest.raises(ScoreError) as e:
        shipped_variants(p)
    assert e.value.key == "variants[2].name" and "twice" in e.value.message


def test_readme_marker_names_every_shipped_variant():
    """The marker's command is the one that regenerates the block: it lists every shipped
    variant, and the committed summaries hold exactly those variants."""
    from cosim.score.command import README_BEGIN, README_END, readme_block

    names = [v.name for v in shipped_variants()]
    cmd = README_BEGIN.split("`")[1].split()
    assert cmd[:2] == ["cosim", "score"] and cmd[2:-1] == names and cmd[-1] == "--readme"
    for f in ("full.json", "quick.json"):
        s = json.loads((HERE / "summaries" / f).read_text())
        assert [v["name"] for v in s["variants"]] == names, f
        assert [v["description"] for v in s["variants"]] == [
            v.description for v in shipped_variants()], f
    text = (ROOT / "README.md").read_text()
    section = text.split(README_BEGIN, 1)[1].split(README_END, 1)[0]
    assert section.strip() == readme_block().strip()
    for n in names:
        assert section.count(f"| {n} |") == 3, n  # full, its push fractions, quick


@pytest.mark.slow  # a score and two runs: about 3 min on the shared 2-core machine
@pytest.mark.skipif(not (FMUS / "SupervisorCostToGo.fmu").is_file(),
                    reason="project FMUs not built (cosim build)")
def test_component_swap_variant_is_its_scenarios_run(tmp_path):
    """The score's nominal cell of each component-swapping variant equals `cosim run` of a
    scenario written by hand (the variant's scenario, or the base with the swapped file, with
    the protocol's nominal pulses): the same switch time, phase outcomes and deflections."""
    from distributed import Client, LocalCluster

    from cosim.results import run_scenario
    from cosim.score import score
    from cosim.sweep.table import read_results

    prot = tmp_path / "tiny.toml"
    prot.write_text(TINY)
    names = ["cost-to-go-handover", "fast-swingup"]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        res = score(names, protocol=prot, levels={"push_px": [0.0]}, out_dir=tmp_path / "s",
                    client=client, quiet=True, plots=False)
    rows = {r["variant"].split(" #")[0]: r for r in read_results(tmp_path / "s" / "runs").to_pylist()}
    layers = {
        "cost-to-go-handover": f'extends = "{HERE / "variants" / "cost-to-go-handover.toml"}"\n',
        "fast-swingup": 'extends = "thesis-stabilization"\n'
                        '[fmus.swingup]\nfile = "SwingUpLQRFast.fmu"\n',
    }
    for n in names:
        f = tmp_path / f"{n}.toml"
        head, _, rest = layers[n].partition("\n")
        f.write_text(f'{head}\nname = "{n}-by-hand"\nstop_time = 3.2\n{rest}{NOMINAL_DISTURBANCE}')
        m = run_scenario(f, tmp_path / n, quiet=True, plots=False, fmu_dir=FMUS).metrics
        for k in PHASE_METRICS:
            assert m[k] == rows[n][k], (n, k, m[k], rows[n][k])
        assert rows[n]["success"] is True
    v = {x["name"]: x for x in res["variants"]}
    assert v["cost-to-go-handover"]["axes"][0]["handed_over"] == [True]
    # the swaps took: the fast swing-up switches within 0.3 s of its t1 = 0.49 s, long before
    # the thesis trajectory's end (2 s); the cost-to-go rule after the trajectory's end (2 s)
    assert 0.49 <= rows["fast-swingup"]["switch_time_s"] < 0.8
    assert rows["cost-to-go-handover"]["switch_time_s"] >= 2.0


def test_push_fractions_are_the_largest_push_over_the_physical_limit():
    """The committed full score's push fractions (and the README's table of them) are each push
    axis's largest level passed divided by the physical limit of that direction in
    cosim/score/physical_limit.json (the recovery OCP, docs/physical-limit.md)."""
    from cosim.score import push_limit_markdown

    s = json.loads((HERE / "summaries" / "full.json").read_text())
    lim = json.loads((HERE / "physical_limit.json").read_text())["push_impulse_ns"]
    assert s["physical_limit"]["push_impulse_ns"] == lim
    table = push_limit_markdown(s)
    for v in s["variants"]:
        pushes = [a for a in v["axes"] if "direction" in a]
        assert len(pushes) == 4
        for a in pushes:
            best = a["largest_level_passed"]
            want = None if best is None else best / lim[a["direction"]]
            assert a["fraction_of_physical_limit"] == pytest.approx(want)
            assert v["push_fraction_of_physical_limit"][a["direction"]] == pytest.approx(want)
            assert want is None or 0 <= want < 1  # no variant beats what any controller can do
        row = next(ln for ln in table.splitlines() if f"| {v['name']} |" in ln)
        cells = [c.strip() for c in row.strip("|").split("|")][2:]
        assert cells == ["-" if a["fraction_of_physical_limit"] is None
                         else f"{100 * a['fraction_of_physical_limit']:.1f} %" for a in pushes]
