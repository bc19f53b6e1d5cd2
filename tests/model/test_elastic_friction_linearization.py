"""Elastic joints (4.26), friction, and the linearization along a trajectory (4.6)."""

import casadi as ca
import numpy as np

from sip_physics import system
from sip_physics.parameters import flatten, unflatten


def _elastic_energy(x, P):
    q, qd, th, thd = x[:9], x[9:18], x[18:25], x[25:32]
    E = system.energy(q, qd, P)
    for i in range(7):
        E += 0.5 * P.K[i] * (th[i] - q[i]) ** 2 + 0.5 * P.B[i] * thd[i] ** 2
    return E


def test_elastic_energy_conserved(pset):
    """Free elastic system: kinetic + gravity + spring + rotor energy drifts < 1e-8 over 1 s."""
    P = pset.params
    x = ca.SX.sym("x", 32)
    ode = system.elastic_state_derivative(x, ca.SX.zeros(7), ca.SX.zeros(2), P, friction=False)
    integ = ca.integrator("el", "cvodes", {"x": x, "ode": ode}, 0, 1.0,
                          {"abstol": 1e-13, "reltol": 1e-13, "max_num_steps": 500000})
    E = ca.Function("E", [x], [_elastic_energy(x, P)])
    q0 = pset.q0 + 0.1
    x0 = np.r_[q0, 0.3 * np.ones(9), q0[:7] + 0.002, np.zeros(7)]
    xf = np.array(integ(x0=x0)["xf"]).ravel()
    assert abs(float(E(xf)) - float(E(x0))) / abs(float(E(x0))) < 1e-8


def test_elastic_rest_posture_is_an_equilibrium(pset):
    """With the motors at theta = q + K^-1 g_r(q) and motor torque g_r, the motors stay at
    rest and the links accelerate exactly as the gravity-compensated rigid system (only the
    pendulum's tiny asymmetry torque of 2.2.4 remains, |qdd| < 1e-5)."""
    P = pset.params
    q = ca.SX.sym("q", 9)
    th = system.elastic_rest_motor_angles(q, P)
    x = ca.vertcat(q, ca.SX.zeros(9), th, ca.SX.zeros(7))
    g_r = system.gravity_vector(q, P)[:7]
    el = system.elastic_state_derivative(x, g_r, ca.SX.zeros(2), P)
    rigid = system.forward_dynamics(q, ca.SX.zeros(9), g_r, ca.SX.zeros(2), P)
    f = ca.Function("f", [q], [el, rigid])
    q_up = pset.q0.copy(); q_up[7] = 0.0
    for qv in (pset.q0, q_up):
        xdot, qdd_rigid = (np.array(v).ravel() for v in f(qv))
        assert np.abs(xdot[:9]).max() == 0 and np.abs(xdot[18:25]).max() == 0
        assert np.abs(xdot[25:]).max() < 1e-9
        np.testing.assert_allclose(xdot[9:18], qdd_rigid, atol=1e-12)
        assert np.abs(xdot[9:18]).max() < 1e-5


def test_friction_dissipates_exactly_its_power(pset):
    """dE/dt = qd^T tau_f along the rigid dynamics with friction on (tau = 0, F = 0)."""
    P = unflatten(flatten(pset.params))
    P.fv = [0.5] * 9
    P.fc = [0.3] * 9
    x = ca.SX.sym("x", 18)
    f = system.state_derivative(x, ca.SX.zeros(7), ca.SX.zeros(2), P, friction=True)
    E = system.energy(x[:9], x[9:], P)
    dE = ca.jtimes(E, x, f)
    power = ca.dot(x[9:], system.friction_torque(x[9:], P))
    fn = ca.Function("p", [x], [dE, power])
    rng = np.random.default_rng(0)
    for _ in range(20):
        xv = np.r_[rng.uniform(-3, 3, 9), rng.uniform(-2, 2, 9)]
        a, b = (float(v) for v in fn(xv))
        assert b < 0 and abs(a - b) < 1e-9 * max(1.0, abs(b))


def test_linearization_4_6_matches_finite_differences(pset):
    lin = system.linearization(pset.params)
    x = ca.SX.sym("x", 18)
    u = ca.SX.sym("u", 7)
    f = ca.Function("f", [x, u], [system.state_derivative(x, u, ca.SX.zeros(2), pset.params, friction=False)])
    rng = np.random.default_rng(4)
    xv, uv = np.r_[rng.uniform(-2, 2, 9), rng.uniform(-1, 1, 9)], rng.uniform(-10, 10, 7)
    A, B = (np.array(M) for M in lin(xv, uv))
    h = 1e-6
    A_fd = np.column_stack([(np.array(f(xv + h * e, uv)) - np.array(f(xv - h * e, uv))).ravel() / (2 * h) for e in np.eye(18)])
    B_fd = np.column_stack([(np.array(f(xv, uv + h * e)) - np.array(f(xv, uv - h * e))).ravel() / (2 * h) for e in np.eye(7)])
    np.testing.assert_allclose(A, A_fd, atol=1e-5 * np.abs(A).max())
    np.testing.assert_allclose(B, B_fd, atol=1e-6 * np.abs(B).max())
    np.testing.assert_array_equal(A[:9], np.c_[np.zeros((9, 9)), np.eye(9)])
