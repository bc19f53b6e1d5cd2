"""Smoke tests of the push-tuning benchmarks (docs/push-tuning.md): benchmarks/push_lqr_scan.py
(outer-LQR weight scan against the push axes) and benchmarks/push_response.py (tool excursion
after one push), each at its smallest, asserting numbers: the scan's thesis row has the
cascade FMU's own (5.4) gains and passes the pushes protocol 1 says it passes; a tiny push's
excursion is small, positive, zero before the push and linear in the impulse."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _fmu_start(fmu: Path, name: str) -> float:
    xml = zipfile.ZipFile(fmu).read("modelDescription.xml").decode()
    m = re.search(r'<ScalarVariable name="' + re.escape(name) + r'"[^>]*>\s*<Real[^>]*start="([^"]+)"', xml)
    assert m, name
    return float(m.group(1))


def test_push_lqr_scan_thesis_row_smoke(project_fmus, tmp_path):
    """The candidate (1, 1, 15, 1, 5; R = 1) is (5.4): its k_q8, k_q9 are the start values of
    the built CascadeStabilizer.fmu (what the thesis variant runs with), its fastest outer pole
    10.58 rad/s; over sr-inverse it passes the +x pushes 0 and 0.004 N s (protocol 1: up to
    0.008), and the fraction of the physical limit is 0.004 N s over cosim/score/physical_limit.json's."""
    out = tmp_path / "scan.jsonl"
    r = subprocess.run([sys.executable, "-m", "benchmarks.push_lqr_scan", "--candidate", "1,1,15,1,5,1",
                        "--axes", "push_px", "--levels", "push_px=0.0,0.004", "--workers", "1",
                        "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    (rec,) = [json.loads(x) for x in out.read_text().splitlines()]
    fmu = project_fmus / "CascadeStabilizer.fmu"
    for name in ("q8", "q9"):
        for i, k in enumerate(rec[f"k_{name}"], start=1):
            assert k == pytest.approx(_fmu_start(fmu, f"k_{name}[{i}]"), abs=1e-6), (name, i)
    assert rec["fastest_pole_rad_s"] == pytest.approx(10.577, abs=1e-3)
    ax = rec["axes"]["push_px"]
    assert ax["levels"] == [0.0, 0.004] and ax["success"] == [True, True] and ax["why"] == ["ok", "ok"]
    assert ax["largest_level_passed"] == 0.004
    limit = json.loads((ROOT / "cosim" / "score" / "physical_limit.json").read_text())["push_impulse_ns"]["+x"]
    assert ax["fraction_of_physical_limit"] == pytest.approx(0.004 / limit, rel=1e-9)
    from benchmarks.push_lqr_scan import table

    assert table([rec]).splitlines()[2] == "| 1 | 1 | 15 | 1 | 5 | 1 | 10.6 | 0.004 |  |"


def test_push_response_tiny_push_smoke(project_fmus):
    """A 0.001 N s push along +x on sr-inverse: the tool's deviation from the unpushed run is 0
    before the push (the same run up to it), small and positive after it, doubles for 0.002 N s
    (the loop is linear for small pushes), and violates no limit."""
    from benchmarks.push_response import response
    from cosim.score import shipped_variants

    v = {x.name: x for x in shipped_variants()}["sr-inverse"]
    cascade = {k.split(".", 1)[1]: x for k, x in v.parameters.items()}
    a = response(cascade, "+x", 0.001, stop_time=4.0)
    b = response(cascade, "+x", 0.002, stop_time=4.0)
    assert a["deviation_before_push_mm"] == 0.0 and b["deviation_before_push_mm"] == 0.0
    assert 1.0 < a["tool_excursion_mm"] < 40.0
    assert b["tool_excursion_mm"] / a["tool_excursion_mm"] == pytest.approx(2.0, rel=0.01)
    assert a["within_limits"] is True and a["balanced"] is True and a["limit_violations"] in ([], "[]")
    assert 0.0 < a["pendulum_max_deg"] < 2.0
    assert a["error_to_r0_at_push_mm"] == b["error_to_r0_at_push_mm"]
