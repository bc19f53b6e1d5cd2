"""The singularity-robust inverse of this project's cascade variant (cascade_law
``sr_lambda_max``, ``sr_mu0``; docs/sweeps.md): CasADi law vs the numpy reference near the
stretched-elbow singularity, and exactly the thesis's (4.23) away from it or when off."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "controllers"))

import common as C  # noqa: E402  (tests/controllers/common.py)

from pyfmu_controllers import cascade_law, laws  # noqa: E402


@pytest.fixture(scope="module")
def cascade():
    return C.law("cascade")  # (law, CasADi function): built once for this module


def _io(q4: float, seed: int):
    rng = np.random.default_rng(seed)
    q = np.r_[C.pset().q0[:7], 0.0, 0.0] + rng.uniform(-0.05, 0.05, 9)
    q[3] = q4
    qd = rng.uniform(-0.5, 0.5, 9)
    xd = np.r_[1.0, rng.normal(scale=0.01, size=2), 0.76, 0.0, rng.normal(scale=0.1, size=2)]
    return xd, np.r_[q, qd, 1.0]


def test_sr_inverse_matches_reference_near_singularity(cascade):
    lw, fn = cascade
    m = C.model()
    for i, q4 in enumerate((0.02, 0.1, 0.3)):  # mu = det(J J^T) far below sr_mu0 = 9e-4
        xd, u = _io(q4, i)
        J = m.tool_jacobian(u[:9])
        assert np.linalg.det(J @ J.T) < cascade_law.SR_MU0
        p = lw.parameter_values(sr_lambda_max=0.1)
        y, xn = lw.step(1.0, xd, u, p, fn=fn)
        y_ref, xn_ref = cascade_law.reference_step(xd, u, laws.unpack(lw.parameters, p), m)
        C.assert_close(y, y_ref, 1e-8, f"SR cascade y at q4 = {q4}")
        # the damping changes the torque there (it is not the exact (4.23))
        y0, _ = lw.step(1.0, xd, u, lw.parameter_values(), fn=fn)
        assert np.max(np.abs(y0[:7] - y[:7])) > 1e-3


def test_sr_inverse_is_exact_4_23_away_from_singularity(cascade):
    """mu >= sr_mu0 (r0 has mu = 4.3e-3): lambda = 0, the same torques bit for bit."""
    lw, fn = cascade
    for i in range(5):
        xd, u = _io(float(C.pset().q0[3]), 10 + i)
        y_sr, xn_sr = lw.step(1.0, xd, u, lw.parameter_values(sr_lambda_max=0.1), fn=fn)
        y0, xn0 = lw.step(1.0, xd, u, lw.parameter_values(), fn=fn)
        assert np.array_equal(y_sr, y0) and np.array_equal(xn_sr, xn0)
