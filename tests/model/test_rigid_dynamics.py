"""The rigid 9-DOF model (2.35)-(2.43) against structure, physics and Pinocchio."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from sip_physics import system

from .conftest import random_states
from .pinocchio_reference import build


def test_mass_matrix_symmetric_positive_definite(rigid):
    for q, _ in random_states(100):
        D = rigid["D"](q)
        assert np.abs(D - D.T).max() < 1e-14
        assert np.linalg.eigvalsh(D).min() > 1e-6


def test_composite_mass_matrix_equals_2_35(pset, rigid):
    q = ca.SX.sym("q", 9)
    crba = ca.Function("crba", [q], [system.dyn.composite_mass_matrix(system.joints(q, pset.params))])
    for qv, _ in random_states(20, seed=8):
        np.testing.assert_allclose(np.array(crba(qv)), rigid["D"](qv), rtol=0, atol=1e-13)


def test_ddot_minus_2c_is_skew_symmetric(rigid):
    worst = 0.0
    for q, qd in random_states(20):
        N = rigid["Ddot"](q, qd) - 2 * rigid["C"](q, qd)
        worst = max(worst, np.abs(N + N.T).max())
    assert worst < 1e-9


def test_rnea_equals_lagrangian_terms(rigid):
    """RNEA (used by the FMUs) equals D qdd + C qd + g built from (2.35)-(2.38)."""
    rng = np.random.default_rng(5)
    for q, qd in random_states(20):
        qdd = rng.uniform(-5, 5, 9)
        lagrange = rigid["D"](q) @ qdd + rigid["C"](q, qd) @ qd + rigid["g"](q)
        np.testing.assert_allclose(rigid["id"](q, qd, qdd), lagrange, rtol=0, atol=1e-10)


def test_external_force_enters_as_jacobian_transpose(rigid):
    rng = np.random.default_rng(7)
    for q, qd in random_states(10):
        F = rng.uniform(-1, 1, 2)
        diff = rigid["bias"](q, qd, [0, 0]) - rigid["bias"](q, qd, F)
        np.testing.assert_allclose(diff, rigid["tau_ext"](q, F), atol=1e-12)


def test_energy_conserved_without_input(pset):
    """Free motion (tau = 0, F = 0, no friction) over 2 s: relative energy drift < 1e-8."""
    P = pset.params
    x = ca.SX.sym("x", 18)
    ode = system.state_derivative(x, ca.SX.zeros(7), ca.SX.zeros(2), P, friction=False)
    integ = ca.integrator("free", "cvodes", {"x": x, "ode": ode}, 0.0, 2.0,
                          {"abstol": 1e-13, "reltol": 1e-13, "max_num_steps": 200000})
    E = ca.Function("E", [x], [system.energy(x[:9], x[9:], P)])
    x0 = np.r_[pset.q0 + [0.3, 0.2, -0.4, 0.5, 0.3, -0.2, 0.1, -1.0, 0.4], 0.5 * np.ones(7), 2.0, -1.5]
    xf = np.array(integ(x0=x0)["xf"]).ravel()
    E0, E1 = float(E(x0)), float(E(xf))
    assert np.abs(xf[:9] - x0[:9]).max() > 0.5, "the motion must be non-trivial"
    assert abs(E1 - E0) / abs(E0) < 1e-8


@pytest.fixture(scope="module")
def pinocchio_model():
    model, end = build()
    return model, model.createData(), end


def test_against_pinocchio(rigid, pinocchio_model):
    """D, C qd, g and forward dynamics agree with Pinocchio at 25 random states (1e-9)."""
    model, data, _ = pinocchio_model
    rng = np.random.default_rng(11)
    for q, qd in random_states(25, seed=3):
        tau = rng.uniform(-20, 20, 7)
        Dp = pin.crba(model, data, q)
        Dp = np.triu(Dp) + np.triu(Dp, 1).T
        gp = pin.computeGeneralizedGravity(model, data, q)
        Cqd_p = pin.rnea(model, data, q, qd, np.zeros(9)) - gp
        qdd_p = pin.aba(model, data, q, qd, np.r_[tau, 0, 0])
        np.testing.assert_allclose(rigid["D"](q), Dp, rtol=0, atol=1e-9)
        np.testing.assert_allclose(rigid["g"](q), gp, rtol=0, atol=1e-9)
        np.testing.assert_allclose(rigid["C"](q, qd) @ qd, Cqd_p, rtol=0, atol=1e-9)
        np.testing.assert_allclose(rigid["bias"](q, qd, [0, 0]) - rigid["g"](q), Cqd_p, rtol=0, atol=1e-9)
        np.testing.assert_allclose(rigid["fd"](q, qd, tau, [0, 0]), qdd_p, rtol=1e-9, atol=1e-9)


def test_disturbance_against_pinocchio(rigid, pinocchio_model):
    """tau_ext (2.41) equals Pinocchio's rod-end Jacobian transposed times F."""
    model, data, end = pinocchio_model
    rng = np.random.default_rng(13)
    for q, _ in random_states(10, seed=4):
        F = rng.uniform(-1, 1, 2)
        J = pin.computeFrameJacobian(model, data, q, end, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(rigid["tau_ext"](q, F), J[:3].T @ np.r_[F, 0], atol=1e-12)
