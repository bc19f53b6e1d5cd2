"""Every benchmark runs (issue 19 item 5): each at tiny sizes, its JSON checked for the
numbers that do not depend on the machine (agreement with its reference, zero allocations,
orderings of statistics). No wall-clock assertion. bench_sweep has its own smoke test (it is
being rewritten elsewhere); the benchmarks that build FMUs or solve the OCP from scratch
(cli, export, plants, modelica, trajectory: 20 s to minutes even at their smallest) are
marked slow."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def bench(name: str, *args: str, timeout: float = 600) -> dict:
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / f"bench_{name}.py"), *args],
                       cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout)


def _finite_positive(*xs):
    return all(isinstance(x, (int, float)) and math.isfinite(x) and x > 0 for x in xs)


def test_bench_controllers_smoke(project_fmus):
    """Issue 24 item 4: the harness replays the inputs each controller saw in a run of the
    default scenario and drives Boolean and Integer variables (the Supervisor has
    a Boolean input and output and an Integer output; this failed with "fmi2SetReal: enable
    (vr 26) is a Boolean variable"); the FMI run's outputs equal the bare generated code's
    (checksums); no malloc/calloc/realloc inside fmi2Set/Get/DoStep after initialization
    (counted by interposing malloc in the harness, which the init counts prove works: the
    TVLQR's 2001 x 151 table, 2,417,208 bytes, is on the heap)."""
    d = bench("controllers", "--only", "Supervisor,SwingUpLQR", "--steps", "300", "--warmup",
              "50", "--repeat", "1")
    assert set(d["controllers"]) == {"Supervisor", "SwingUpLQR"} and d["scenario"] == "thesis-stabilization"
    assert {c["inputs"] for c in d["controllers"].values()} == {"default scenario"}
    for name, c in d["controllers"].items():
        assert c["checksums_agree"], name
        assert c["step_allocations"] == 0 and c["step_frees"] == 0, name
        assert c["memory"]["init_allocations"] >= 1 and c["memory"]["heap_bytes_after_init"] > 0
        s = c["do_step"]
        assert 0 <= s["p50_us"] <= s["p999_us"] <= s["max_us"], name
        assert c["memory"]["binary_bytes"] >= c["memory"]["text_bytes"] > 0
    assert d["controllers"]["SwingUpLQR"]["memory"]["heap_bytes_after_init"] >= 2001 * 151 * 8
    assert d["controllers"]["Supervisor"]["n_outputs"] >= 2
    assert d["no_allocation_after_init"] is True and d["step_allocations"] == 0


def test_bench_master_smoke():
    d = bench("master", "--fmus", "2", "--steps", "300", "--repeat", "1", "--scenario", "")
    assert (d["fmus"], d["steps"]) == (2, 300)
    assert _finite_positive(d["master_us_per_step"], d["master_python_us_per_step"],
                            d["raw_ctypes_us_per_step"], d["fmu_only_us_per_step"])
    assert d["real_time_ceiling_x"] == pytest.approx(1e3 / d["master_us_per_step"], rel=0.01)


def test_bench_libcosim_smoke():
    """Both engines run the same TVLQR loop; their recordings agree to 1e-9."""
    pytest.importorskip("libcosimpy")
    d = bench("libcosim", "--repeat", "1", "--skip-chain")
    t = d["tvlqr_loop"]
    assert (t["fmus"], t["steps"]) == (3, 2000)
    assert t["max_abs_diff"] < 1e-9
    assert _finite_positive(t["ours_jacobi_us_per_step"], t["libcosim_us_per_step"])


@pytest.mark.slow
def test_bench_cli_smoke():
    """The no-change run figures, also beside one busy core (issue 19 "Must show")."""
    d = bench("cli", "--repeat", "1", "--stop-time", "0.05", "--no-critical-path")
    assert d["busy_cores"] == 1 and d["stop_time_s"] == 0.05
    assert _finite_positive(d["no_change_run_s"], d["no_change_run_no_plots_s"],
                            d["no_change_run_busy_cores_s"])
    assert d["busy_over_idle"] == pytest.approx(d["no_change_run_busy_cores_s"]
                                                / d["no_change_run_s"], abs=2e-3)
    assert d["check_imports_casadi"] is False


@pytest.mark.slow
def test_bench_trajectory_smoke():
    """Step 1 at N = 80 reproduces the objective of Table 3.2 (J = 34.0357)."""
    d = bench("trajectory", "--nodes", "80", "--no-references")
    st = d["stages"]["cartesian_n80"]
    assert st["status"] == "Solve_Succeeded" and st["objective"] == pytest.approx(34.0357, abs=1e-4)


@pytest.mark.slow
def test_bench_export_smoke():
    d = bench("export", "--repeat", "1")
    assert d["bit_identical"] is True and d["c_driver_bit_identical"] is True
    # the limit is 2 cores over the C driver's seconds per run of 10 000 steps
    assert d["c_driver_limit_runs_per_s_2_cores"] == pytest.approx(
        2 / (d["c_driver_us_per_step"] * 1e-6 * d["steps"]), rel=1e-2)


@pytest.mark.slow
def test_bench_plants_smoke():
    d = bench("plants", "--no-pinocchio-cxx")
    assert set(d["plants"]) >= {"SphericalPendulumRobot", "SphericalPendulumCartesian"}
    assert _finite_positive(d["jacobian_seed_by_seed_over_derivatives"])


@pytest.mark.slow
def test_bench_modelica_smoke():
    d = bench("modelica", "SphericalPendulumCartesian")["SphericalPendulumCartesian"]
    assert d["sorting"].startswith("BLT") and d["ode_instructions"] > 0
