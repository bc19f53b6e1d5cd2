"""Pendulum with Cartesian input (2.20-2.27), tool Jacobian (2.29) and its derivative."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from sip_physics import kinematics as kin
from sip_physics import pendulum

from .pinocchio_reference import build


@pytest.fixture(scope="module")
def pend(pset):
    P = pset.params
    x = ca.SX.sym("x", 10)
    u = ca.SX.sym("u", 3)
    F = ca.SX.sym("F", 2)
    f = ca.Function("f", [x, u, F], [pendulum.state_derivative(x, u, F, P)])
    return {"f": lambda *a: np.array(f(*a)).ravel(), "lin": pendulum.linearization(P),
            "E": ca.Function("E", [x], [pendulum.energy(x, P)])}


@pytest.fixture(scope="module")
def robot(pset):
    d = pset.params.d
    q = ca.SX.sym("q", 7)
    qd = ca.SX.sym("qd", 7)
    return {
        "J": ca.Function("J", [q], [kin.tool_jacobian(q, d)]),
        "Jdot": ca.Function("Jd", [q, qd], [kin.tool_jacobian_dot(q, qd, d)]),
        "T": ca.Function("T", [q], [kin.robot_frames(q, d)[-1]]),
    }


def r0(robot, pset):
    return np.array(robot["T"](pset.q0[:7]))[:3, 3]


def test_start_posture_has_the_tool_orientation_of_2_3(robot, pset):
    T = np.array(robot["T"](pset.q0[:7]))
    np.testing.assert_allclose(T[:3, :3], [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-15)


EQUILIBRIA = {  # (2.23a-c) with Z = 0, and which kind of posture each is
    1: ((0.0, 0.0), "vertical"), 2: ((0.0, np.pi), "vertical"),
    3: ((np.pi / 2, np.pi / 2), "horizontal"), 4: ((np.pi / 2, -np.pi / 2), "horizontal"),
    5: ((-np.pi / 2, np.pi / 2), "horizontal"), 6: ((-np.pi / 2, -np.pi / 2), "horizontal"),
}


@pytest.mark.parametrize("k", sorted(EQUILIBRIA))
def test_equilibria_2_23(pset, k):
    """The exact rest postures lie within the thesis's stated deviation of the rounded (2.23):
    2e-8 rad from vertical, 8e-4 rad from horizontal; residual there below 1e-7."""
    (q8, q9), kind = EQUILIBRIA[k]
    qp = ca.SX.sym("qp", 2)
    x = ca.vertcat(qp, 0, 0, 0.7, 0.0, 0.0, 0, 0, 0)
    f = ca.Function("g", [qp], [pendulum.state_derivative(x, ca.SX.zeros(3), ca.SX.zeros(2), pset.params)[2:4]])
    sol = ca.rootfinder("eq", "newton", f, {"abstol": 1e-14})
    qe = np.array(sol([q8, q9])).ravel()
    tol = 2e-8 if kind == "vertical" else 8e-4
    assert np.abs(qe - [q8, q9]).max() <= tol
    assert np.abs(np.array(f(qe))).max() < 1e-7


def test_upright_and_hanging_are_equilibria_2_24(pset):
    """Residual of the equilibrium condition (2.22), dV/dq_p at rest, below 1e-7 N m."""
    qp = ca.SX.sym("qp", 2)
    V = pendulum.energy(ca.vertcat(qp, 0, 0, 0.7, 0.0, 0.0, 0, 0, 0), pset.params)
    dV = ca.Function("dV", [qp], [ca.gradient(V, qp)])
    for q in ([0.0, 0.0], [np.pi, 0.0]):
        assert np.abs(np.array(dV(q))).max() < 1e-7


def test_upright_linearization_has_structure_4_10(pend):
    A, B, Bd = (np.array(M) for M in pend["lin"](np.r_[0, 0, 0, 0, 0.7, 0, 0, 0, 0, 0], [0, 0, 0], [0, 0]))
    # kinematic rows
    np.testing.assert_array_equal(A[0:2, 2:4], np.eye(2))
    np.testing.assert_array_equal(A[4:7, 7:10], np.eye(3))
    # (q8, rdd_y) and (q9, rdd_x) decoupled: q8 row depends on q8 only, q9 row on q9 only
    assert abs(A[2, 0]) > 10 and abs(A[3, 1]) > 10
    assert abs(A[2, 1]) < 1e-6 * abs(A[2, 0]) and abs(A[3, 0]) < 1e-6 * abs(A[3, 1])
    assert np.abs(A[2:4, 2:]).max() < 1e-9  # no velocity or position coupling upright
    assert abs(B[2, 1]) > 1 and abs(B[3, 0]) > 1
    assert abs(B[2, 0]) < 1e-6 * abs(B[2, 1]) and abs(B[3, 1]) < 1e-6 * abs(B[3, 0])
    assert np.abs(B[2:4, 2]).max() < 1e-6 * abs(B[2, 1])  # rdd_z does not tip the upright rod
    np.testing.assert_array_equal(B[7:10], np.eye(3))
    assert abs(Bd[2, 1]) > 1 and abs(Bd[3, 0]) > 1


def test_pendulum_energy_conserved_with_base_at_rest(pend, pset):
    x = ca.SX.sym("x", 10)
    ode = pendulum.state_derivative(x, ca.SX.zeros(3), ca.SX.zeros(2), pset.params)
    integ = ca.integrator("p", "cvodes", {"x": x, "ode": ode}, 0, 2.0, {"abstol": 1e-13, "reltol": 1e-13})
    x0 = np.r_[2.5, 0.3, 1.0, -2.0, 0.7, 0.0, 0.0, 0, 0, 0]
    xf = np.array(integ(x0=x0)["xf"]).ravel()
    E0, E1 = float(pend["E"](x0)), float(pend["E"](xf))
    assert abs(E1 - E0) < 1e-9 * max(1.0, abs(E0))


def test_pendulum_model_equals_complete_system_under_pure_translation(pend, robot, pset, rigid):
    """With the robot moving the flange in pure translation (velocity v, acceleration a), the
    complete system's pendulum accelerations equal the Cartesian-input model's (2.25)."""
    rng = np.random.default_rng(3)
    qr = pset.q0[:7]
    J = np.array(robot["J"](qr))
    for _ in range(10):
        v, a = rng.uniform(-0.5, 0.5, 3), rng.uniform(-3, 3, 3)
        qp, qpd = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        qrd = np.linalg.pinv(J) @ np.r_[v, 0, 0, 0]
        qrdd = np.linalg.pinv(J) @ (np.r_[a, 0, 0, 0] - np.array(robot["Jdot"](qr, qrd)) @ qrd)
        q, qd = np.r_[qr, qp], np.r_[qrd, qpd]
        # rows 8, 9 of (2.42): D_pr qdd_r + D_pp qdd_p + h_p = 0
        D = rigid["D"](q)
        h = rigid["bias"](q, qd, [0, 0])
        qpdd_sys = np.linalg.solve(D[7:, 7:], -(D[7:, :7] @ qrdd + h[7:]))
        x = np.r_[qp, qpd, r0(robot, pset), v]
        np.testing.assert_allclose(pend["f"](x, a, [0, 0])[2:4], qpdd_sys, rtol=1e-9, atol=1e-9)


def test_tool_jacobian_against_pinocchio_and_finite_differences(robot, pset):
    model, _ = build()
    data = model.createData()
    flange = model.addFrame(pin.Frame("flange", 7, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    data = model.createData()
    rng = np.random.default_rng(9)
    for _ in range(10):
        qr, qrd = rng.uniform(-2, 2, 7), rng.uniform(-1, 1, 7)
        q = np.r_[qr, 0, 0]
        Jp = pin.computeFrameJacobian(model, data, q, flange, pin.LOCAL_WORLD_ALIGNED)[:, :7]
        np.testing.assert_allclose(np.array(robot["J"](qr)), Jp, atol=1e-12)
        h = 1e-6
        Jdot_fd = (np.array(robot["J"](qr + h * qrd)) - np.array(robot["J"](qr - h * qrd))) / (2 * h)
        np.testing.assert_allclose(np.array(robot["Jdot"](qr, qrd)), Jdot_fd, atol=1e-8)
