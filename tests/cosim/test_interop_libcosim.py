"""Interoperability: the same connected FMUs in OSP libcosim (libcosimpy) and in our master.

libcosim's fixed-step algorithm passes values between FMUs once per step (every FMU steps on
the inputs transferred after the previous step), which is our ``coupling = "jacobi"``; both
engines start from consistent values (libcosim iterates the exchange in initialization mode,
our master does one Gauss-Seidel pass there). So with the same FMUs, parameters and grid the
recorded trajectories must agree to rounding. See :mod:`cosim.interop` for the mapping.

Systems (real FMUs from ``fmu_catalog.build.build_all``, in ``build/fmus`` or
``COSIM_TEST_FMU_DIR``):

- the closed loop plant + swing-up TVLQR (q, qd fed back directly: one step of Jacobi delay,
  stable over the whole 2 s trajectory) + 0.1 N disturbance pulses (``interop-tvlqr-loop``);
- the full thesis swing-up loop (plant, sensors, TVLQR, cascade, supervisor) over 50 ms: with
  three feedthrough hops Jacobi's delay makes it diverge (NaN after about 85 ms), and both
  engines must diverge along the same trajectory.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

try:
    import libcosimpy.CosimExecution  # noqa: F401
except ImportError as e:  # the only reason to skip: the second engine is not there
    pytest.skip(f"libcosimpy (OSP libcosim) cannot be imported ({e}); it is in the test "
                "extra: pip install libcosimpy", allow_module_level=True)

from cosim.interop import (TVLQR_LOOP_FMUS, compare_results, first_inexact_step,  # noqa: E402
                           run_libcosim, tvlqr_loop_scenario)
from cosim.master import simulate  # noqa: E402
from cosim.scenario import load_scenario, resolve  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
FMU_DIR = Path(os.environ.get("COSIM_TEST_FMU_DIR", ROOT / "build" / "fmus"))
FULL_LOOP_FMUS = ["SphericalPendulumRobot", "Sensors", "SwingUpLQR", "CascadeStabilizer",
                  "Supervisor"]
TOL = 1e-9


@pytest.fixture(scope="module")
def fmu_dir() -> Path:
    from fmu_catalog.build import build_all

    build_all(FMU_DIR, names=sorted(set(TVLQR_LOOP_FMUS + FULL_LOOP_FMUS)))  # no-op if current
    return FMU_DIR


@pytest.fixture(scope="module")
def tvlqr_loop(fmu_dir):
    """(resolved, ours with jacobi, ours with gauss-seidel, libcosim) over 2 s."""
    resolved = resolve(tvlqr_loop_scenario(fmu_dir, stop_time=2.0, pulse=0.1))
    ours = simulate(resolved, coupling="jacobi")
    gs = simulate(resolved, coupling="gauss-seidel")
    theirs = run_libcosim(resolved)
    return resolved, ours, gs, theirs


def test_time_grids_are_identical(tvlqr_loop):
    resolved, ours, _, theirs = tvlqr_loop
    assert ours.steps == theirs.steps == 2000
    assert ours.names == theirs.names
    # libcosim's integer nanoseconds are exactly k * 1 ms; ours t_0 + k h rounds onto them
    np.testing.assert_array_equal(theirs.time_ns, np.arange(2001) * 1_000_000)
    np.testing.assert_array_equal(np.round(ours.time * 1e9).astype(np.int64), theirs.time_ns)


def test_tvlqr_loop_agrees_with_libcosim(tvlqr_loop):
    resolved, ours, _, theirs = tvlqr_loop
    cmp = compare_results(ours, theirs)
    assert cmp["max_abs_diff"] < TOL, cmp
    # the loop is non-trivial: feedback active, disturbance pulses applied, and it tracks
    u = np.abs(ours.values[:, [ours.index(f"swingup.u_lqr[{i}]") for i in range(1, 8)]])
    assert u.max() > 0.5                                          # Nm of LQR feedback
    fx = ours.get("plant.F_ext[1]")
    assert np.count_nonzero(fx) == 50 and fx.max() == pytest.approx(0.1)
    q = ours.values[:, [ours.index(f"plant.q[{i}]") for i in range(1, 10)]]
    q_d = ours.values[:, [ours.index(f"swingup.q_d[{i}]") for i in range(1, 10)]]
    assert np.degrees(np.abs(q - q_d)).max() < 10.0               # stable with the delay
    assert abs(q[-1, 7]) < np.radians(10) and abs(q[0, 7] - np.pi) < 1e-12  # swung up


def test_rows_are_bit_identical_until_libcosim_step_size_rounds(tvlqr_loop):
    """The only systematic difference: libcosim's h is t_{k+1} - t_k in double."""
    resolved, ours, _, theirs = tvlqr_loop
    k = first_inexact_step(0.001, 2000)
    assert k == 8  # 9e6/1e9 - 8e6/1e9 != 0.001 in double
    np.testing.assert_array_equal(ours.values[: k + 1], theirs.values[: k + 1])
    assert np.abs(ours.values - theirs.values).max() > 0.0  # and then rounding shows up


def test_gauss_seidel_is_not_what_libcosim_does(tvlqr_loop):
    resolved, ours, gs, theirs = tvlqr_loop
    np.testing.assert_array_equal(gs.values[0], theirs.values[0])  # same initialization
    assert compare_results(gs, theirs)["max_abs_diff"] > 1e-3     # the test can tell apart


def test_observed_inputs_lag_one_step(fmu_dir, tvlqr_loop):
    """libcosim observes an input after the step it was used in; we record it when set."""
    resolved, ours, _, _ = tvlqr_loop
    rec = [("plant", f"tau[{i}]") for i in range(1, 8)] + [("plant", "F_ext[1]"),
                                                          ("plant", "F_ext[2]")]
    held = run_libcosim(resolved, inputs="fmu", record=rec)
    mine = ours.values[:, [ours.index(f"{f}.{v}") for f, v in rec]]
    assert np.abs(held.values[0] - mine[0]).max() == 0.0           # t_0: initialization
    assert np.abs(held.values[1:] - mine[:-1]).max() < TOL         # t_k: the input of step k-1
    assert np.abs(held.values[1:] - mine[1:]).max() > 1e-3
    on = np.nonzero(held.get("plant.F_ext[1]"))[0]
    assert (on[0], on[-1]) == (301, 350)                           # pulse 0.3 s .. 0.35 s


def test_full_swingup_loop_diverges_identically(fmu_dir):
    resolved = resolve(load_scenario("thesis-swingup"), fmu_dir=fmu_dir)
    ours = simulate(resolved, coupling="jacobi", stop_time=0.05)
    theirs = run_libcosim(resolved, stop_time=0.05)
    cmp = compare_results(ours, theirs)
    assert cmp["rows"] == 51 and cmp["variables"] > 80
    assert cmp["max_abs_diff"] < TOL, cmp
    tau = ours.values[:, [ours.index(f"plant.tau[{i}]") for i in range(1, 8)]]
    assert np.abs(tau).max() > 10.0  # Nm: well into the divergence, not a quiet start
