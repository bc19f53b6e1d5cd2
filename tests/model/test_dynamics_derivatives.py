"""The analytic derivatives of the forward dynamics (sip_physics/dynamics_derivatives.py,
issue 12): against Pinocchio's computeABADerivatives on its independent model of the chain, and
the closed-form RNEA derivatives against CasADi's automatic differentiation of the RNEA."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from sip_physics import dynamics as dyn
from sip_physics import dynamics_derivatives as dd
from sip_physics import system

from .conftest import random_states
from .pinocchio_reference import build


@pytest.fixture(scope="module")
def fdd(pset):
    P = pset.params
    q, qd, tau, F = ca.SX.sym("q", 9), ca.SX.sym("qd", 9), ca.SX.sym("tau", 7), ca.SX.sym("F", 2)
    out = dd.forward_dynamics_derivatives(q, qd, system.input_map(tau), F, P, friction=False)
    return ca.Function("fdd", [q, qd, tau, F], list(out))


def test_equal_pinocchio_aba_derivatives(fdd):
    """d qdd / d(q, qd, tau) equal Pinocchio's computeABADerivatives at 10 random states to
    1e-9 relative (the two models agree to about that, see test_rigid_dynamics)."""
    model, _ = build()
    data = model.createData()
    rng = np.random.default_rng(21)
    for q, qd in random_states(10, seed=8):
        tau = rng.uniform(-20, 20, 7)
        qdd, Aq, Aqd, Minv, _ = (np.array(v) for v in fdd(q, qd, tau, [0.0, 0.0]))
        pin.computeABADerivatives(model, data, q, qd, np.r_[tau, 0, 0])
        Minv_p = np.triu(data.Minv) + np.triu(data.Minv, 1).T
        np.testing.assert_allclose(qdd.ravel(), pin.aba(model, data, q, qd, np.r_[tau, 0, 0]), rtol=1e-9, atol=1e-9)
        for got, ref in ((Aq, data.ddq_dq), (Aqd, data.ddq_dv), (Minv[:, :7], Minv_p[:, :7])):
            assert np.abs(got - ref).max() <= 1e-9 * np.abs(ref).max()


def test_rnea_derivatives_equal_automatic_differentiation(pset):
    """The closed form (world-frame Carpentier-Mansard) equals CasADi's Jacobians of the RNEA
    (2.43) with the rod-end force, at random (q, qd, qdd, F), to 1e-13 relative."""
    P = pset.params
    q, qd, qdd, F = ca.SX.sym("q", 9), ca.SX.sym("qd", 9), ca.SX.sym("qdd", 9), ca.SX.sym("F", 2)
    js = system.joints(q, P)
    pe = system.rod_end_position(q, P)
    F3 = system.external_force(F)
    ID = dyn.rnea(js, qd, qdd, P.g, (F3, pe))
    ref = ca.Function("ref", [q, qd, qdd, F], [ca.jacobian(ID, q), ca.jacobian(ID, qd), ca.jacobian(ID, F)])
    dq, dqd, dF = dd.rnea_derivatives(dd._Chain.of(js, qd, P.g), qdd, F3, pe, js)
    got = ca.Function("got", [q, qd, qdd, F], [dq, dqd, dF[:, :2]])
    rng = np.random.default_rng(4)
    for _ in range(10):
        args = [rng.uniform(-3, 3, 9), rng.uniform(-2, 2, 9), rng.uniform(-5, 5, 9), rng.uniform(-10, 10, 2)]
        for g, r in zip(got(*args), ref(*args)):
            g, r = np.array(g), np.array(r)
            assert np.abs(g - r).max() <= 1e-13 * np.abs(r).max()


def test_bias_forces_equal_rnea(pset):
    """The bias forces of the spatial pass (used for qdd in the Jacobian) equal dynamics.rnea."""
    P = pset.params
    q, qd = ca.SX.sym("q", 9), ca.SX.sym("qd", 9)
    js = system.joints(q, P)
    f = ca.Function("f", [q, qd], [dd._Chain.of(js, qd, P.g).bias(), dyn.rnea(js, qd, ca.SX.zeros(9), P.g)])
    for qv, qdv in random_states(5, seed=6):
        a, b = (np.array(v).ravel() for v in f(qv, qdv))
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-12)
