"""docs/fmu-variables.md is generated from the built FMUs and must match them (issue 10.3)."""

from __future__ import annotations

import math
import re
from pathlib import Path

from cosim.fmu_docs import render

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "fmu-variables.md"


def row(text: str, fmu: str, name: str) -> list[str]:
    section = text.split(f"\n## {fmu}\n", 1)[1].split("\n## ", 1)[0]
    line = next(ln for ln in section.splitlines() if ln.startswith(f"| `{name}` |"))
    return [c.strip() for c in line.strip("|").split(" | ")]


def test_the_committed_reference_matches_the_built_fmus(project_fmus):
    fresh = render(project_fmus, "build/fmus")
    assert DOC.read_text() == fresh, ("docs/fmu-variables.md is stale: run `cosim docs` and "
                                      "commit it")


def test_the_reference_states_units_causality_and_start_values(pset, project_fmus):
    """Rows against the parameter set and the FMI contract, not against the generator."""
    text = DOC.read_text()
    name, caus, var, typ, unit, start, desc = row(text, "SphericalPendulumRobot", "q0[1..9]")
    assert (caus, var, typ, unit) == ("parameter", "fixed", "Real", "rad")
    values = [float(x) for x in start.strip("[]").split(",")]
    assert all(math.isclose(a, b, rel_tol=1e-5) for a, b in zip(values, pset.q0, strict=True))
    _, caus, _, _, unit, _, _ = row(text, "SphericalPendulumRobot", "tau[1..7]")
    assert (caus, unit) == ("input", "N.m")
    _, caus, _, _, unit, _, _ = row(text, "SphericalPendulumRobot", "q[1..9]")
    assert (caus, unit) == ("output", "rad")
    g = row(text, "SphericalPendulumRobot", "g")
    assert g[4:6] == ["m/s2", "9.81"]
    fmus = re.findall(r"^## (\w+)$", text, flags=re.M)
    assert fmus == sorted(p.stem for p in project_fmus.glob("*.fmu"))


def test_stale_check_advice_makes_the_check_pass(project_fmus, tmp_path, capsys, monkeypatch):
    """`cosim docs --check` on a non-default file says the command that fixes it (with the
    same --fmu-dir and --out), and running that command makes the check pass."""
    import shlex

    from cosim.cli import main

    monkeypatch.chdir(ROOT)
    out = tmp_path / "vars.md"
    out.write_text("old\n")
    args = ["docs", "--check", "--fmu-dir", str(project_fmus), "--out", str(out)]
    assert main(args) == 1
    said = capsys.readouterr().out
    advice = re.search(r"STALE: run `([^`]+)`", said).group(1)
    assert f"--out {out}" in advice
    assert out.read_text() == "old\n"  # --check writes nothing
    assert main(shlex.split(advice)[1:]) == 0
    assert main(args) == 0 and "up to date" in capsys.readouterr().out
