"""Each control law's CasADi function equals its numpy reference at 100 random inputs (1e-10),
plus the structural facts other code relies on (names, feedthrough, initial states) and
closed-loop checks of the cascade on the rigid model (linearized and nonlinear)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from sip_physics import system
from pyfmu_controllers import cascade_law, disturbance, laws, sensors, supervisor, tvlqr, tvlqr_law
from pyfmu_controllers import weights as W

from . import common as C

N_RANDOM = 100
TOL = 1e-10


def _rng(seed):
    return np.random.default_rng(seed)


# --- TVLQR -------------------------------------------------------------------------------------------


def test_tvlqr_law_matches_reference():
    lw, fn = C.law("tvlqr")
    m = C.model()
    rng = _rng(1)
    i_cg = lw.index("parameters", "robot_gravity_compensated")
    i_t1 = lw.index("parameters", "t1")
    for _ in range(N_RANDOM):
        p = lw.defaults()
        p[i_cg] = rng.integers(0, 2)
        p[i_t1] = rng.uniform(1, 3)
        q = np.r_[C.pset().q0[:7], 0, 0] + rng.uniform(-1, 1, 9)
        x = np.r_[q, rng.uniform(-2, 2, 9)]
        row = np.r_[x + rng.normal(scale=0.1, size=18), rng.normal(scale=20, size=7), rng.normal(scale=30, size=126)]
        t = rng.uniform(0, 4)
        y, xn = lw.step(t, [], x, p, row, fn=fn)
        tau, u_lqr, fin = tvlqr_law.reference_step(t, x, row, p[i_t1], p[i_cg], m.robot_gravity)
        C.assert_close(y, np.r_[tau, u_lqr, fin], TOL, "TVLQR")
        assert xn.size == 0


def test_tvlqr_table_layout_and_index():
    t, x_d, u_d, d = C.demo()
    lw, fn = C.law("tvlqr")
    assert [v.name for v in lw.table.columns] == tvlqr_law.table_column_names()
    assert len(lw.table.columns) == d.table().shape[1] == tvlqr_law.N_TABLE
    # at the node itself the law gives u_d (+ 0 feedback)
    k = 1500
    y, _ = lw.step(t[k], [], x_d[k], None, d.table()[k], fn=fn)
    assert np.allclose(y[:7], u_d[k], rtol=0, atol=1e-12)
    x = x_d[k] + 0.01
    y, _ = lw.step(t[k], [], x, None, d.table()[k], fn=fn)
    assert np.allclose(y[7:14], d.K[k] @ (x - x_d[k]), rtol=1e-12, atol=1e-12)
    assert [tvlqr_law.table_index(tk, 2001) for tk in (-0.1, 0.0, 0.0004, 0.0006, 1.0, 2.0, 5.0)] == \
        [0, 0, 0, 1, 1000, 2000, 2000]
    # finished from t >= t1 on (t1 = 2 s default), robust to the rounding of t_k
    fin = [lw.step(tk, [], x, None, d.table()[k], fn=fn)[0][-1] for tk in (1.999, 2000 * 1e-3, 2.0 - 1e-13, 2.5)]
    assert fin == [0, 1, 1, 1]
    assert lw.output_dependencies()["finished"] == []


# --- cascade -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", ["simulation", "experiment"])
def test_cascade_law_matches_reference(variant):
    lw, fn = C.law("cascade", variant)
    m = C.model()
    rng = _rng(2)
    q_r0 = C.pset().q0[:7]
    for i in range(N_RANDOM):
        over = {"k_q8": lw.parameter_values()[:5] * rng.uniform(0.5, 1.5, 5),
                "K0": rng.uniform(100, 600, 6), "K1": rng.uniform(10, 60, 6),
                "K0n": np.r_[rng.uniform(0, 20, 7), rng.uniform(0, 1, 2)], "K1n": rng.uniform(0, 5, 9),
                "q_r0": q_r0 + rng.uniform(-0.2, 0.2, 7), "B_tilde": rng.uniform(0.1, 2, 7)}
        for flag in ("use_coriolis", "robot_gravity_compensated", "use_elastic_mass", "outer_uses_desired"):
            over[flag] = float(rng.integers(0, 2))
        p = lw.parameter_values(**over)
        q = np.r_[q_r0, 0, 0] + rng.uniform(-0.4, 0.4, 9)
        qd = rng.uniform(-1.5, 1.5, 9)
        xd = np.r_[float(i % 2), rng.normal(scale=0.01, size=2), rng.normal(scale=0.05, size=2) + [0.76, 0.0],
                   rng.normal(scale=0.2, size=2)]
        u = np.r_[q, qd, float(rng.integers(0, 2))]
        y, xn = lw.step(rng.uniform(0, 10), xd, u, p, fn=fn)
        y_ref, xn_ref = cascade_law.reference_step(xd, u, laws.unpack(lw.parameters, p), m)
        C.assert_close(y, y_ref, TOL, f"cascade y, sample {i}")
        C.assert_close(xn, xn_ref, TOL, f"cascade xd_next, sample {i}")


def test_cascade_structure():
    lw, fn = C.law("cascade")
    deps = lw.output_dependencies()
    assert all("enable" not in deps[f"tau[{i}]"] for i in range(1, 8))  # no feedthrough of enable
    assert np.array_equal(lw.initial_state(), np.zeros(7))
    assert [v.name for v in lw.inputs] == [f"q_meas[{i}]" for i in range(1, 10)] + \
        [f"qd_meas[{i}]" for i in range(1, 10)] + ["enable"]
    prm = laws.unpack(lw.parameters, lw.defaults())
    assert np.array_equal(prm["K0"], np.full(6, 484.0)) and np.array_equal(prm["K1"], np.full(6, 44.0))
    assert np.array_equal(prm["K1n"], [3.0] * 7 + [0, 0]) and prm["use_coriolis"] == 1.0
    exp = laws.unpack(C.law("cascade", "experiment")[0].parameters, C.law("cascade", "experiment")[0].defaults())
    assert np.array_equal(exp["K1n"], [1.0] * 7 + [0, 0]) and np.array_equal(exp["k_q8"], W.CASCADE_GAINS_HAND_TUNED)
    assert exp["use_coriolis"] == 0.0 and exp["robot_gravity_compensated"] == 1.0 and exp["use_elastic_mass"] == 1.0


def test_cascade_enable_semantics():
    """Disabled: states stay zero (no wind-up); at enable they start from the measurement."""
    lw, fn = C.law("cascade")
    m = C.model()
    q = np.r_[C.pset().q0[:7], 0.01, -0.02] + 0.01
    qd = np.full(9, 0.05)
    T = m.tool_pose(q)
    zd = m.tool_jacobian(q) @ qd[:7]
    xd = lw.initial_state()
    for _ in range(5):
        y, xd = lw.step(0.0, xd, np.r_[q, qd, 0.0], fn=fn)
        assert np.array_equal(xd, np.zeros(7))
    y0, xd1 = lw.step(0.0, xd, np.r_[q, qd, 1.0], fn=fn)
    # the output of the first enabled sample equals the output while disabled (same state)
    assert np.array_equal(y0, y)
    r, a = T[:3, 3], y0[7:9]
    assert np.allclose(y0[9:11], r[:2], atol=1e-15) and np.allclose(y0[12:14], zd[:2], atol=1e-15)
    assert xd1[0] == 1 and np.allclose(xd1[3:5], r[:2] + W.TS * zd[:2] + W.TS ** 2 / 2 * a, atol=1e-15)
    assert np.allclose(xd1[5:7], zd[:2] + W.TS * a, atol=1e-15)
    r0 = m.tool_pose(np.r_[C.pset().q0[:7], 0, 0])[:3, 3]
    assert np.allclose(xd1[1:3], W.TS * (r[:2] - r0[:2]), atol=1e-16)
    # disabling again resets
    _, xd2 = lw.step(0.0, xd1, np.r_[q, qd, 0.0], fn=fn)
    assert np.array_equal(xd2, np.zeros(7))


def _upright_closed_loop(variant, **overrides):
    """Eigenvalues of the ZOH-discretized rigid model at the upright posture in closed loop with
    the linearized cascade law (enabled, integrators running)."""
    ps = C.pset()
    P = ps.params
    q_e = np.r_[ps.q0[:7], 0.0, 0.0]
    x_e = np.r_[q_e, np.zeros(9)]
    g = C.model().gravity(q_e)[:7]
    A, B = (np.array(M) for M in system.linearization(P)(x_e, g))
    Phi, Gam = tvlqr.zoh(A, B, W.TS)
    lw = cascade_law.cascade_law(ps, variant, **overrides)
    x, xc = ca.SX.sym("x", 18), ca.SX.sym("xc", 6)
    y, xn = lw.function()(0.0, ca.vertcat(1, xc), ca.vertcat(x, 1), lw.defaults(), ca.DM(0, 1))
    jac = ca.Function("closed_loop_jacobian", [x, xc], [ca.jacobian(y[:7], x), ca.jacobian(y[:7], xc),
                                       ca.jacobian(xn[1:], x), ca.jacobian(xn[1:], xc), y[:7], xn[1:]])
    r0 = C.model().tool_pose(q_e)[:3, 3]
    xc_e = np.r_[0.0, 0.0, r0[:2], 0.0, 0.0]
    Hx, Hc, Fx, Fc, tau_e, xc_next = (np.array(M) for M in jac(x_e, xc_e))
    assert np.allclose(tau_e.ravel(), g, atol=1e-12) and np.allclose(xc_next.ravel(), xc_e, atol=1e-15)
    return np.linalg.eigvals(np.block([[Phi + Gam @ Hx, Gam @ Hc], [Fx, Fc]]))


def test_cascade_stabilizes_the_linearized_rigid_system():
    ev = np.abs(_upright_closed_loop("simulation"))
    print(f"\ncascade (simulation) + rigid model at the upright posture: largest |eig| "
          f"{np.array2string(np.sort(ev)[-4:], precision=6)}")
    assert ev.max() < 1
    # experiment gains and simplifications (C = 0) on the rigid model, gravity not compensated
    # by a robot controller, without D~: stable as well
    ev = np.abs(_upright_closed_loop("experiment", robot_gravity_compensated=0.0, use_elastic_mass=0.0))
    print(f"cascade (experiment, D~ off) + rigid model: largest |eig| {ev.max():.6f}")
    assert ev.max() < 1


def test_cascade_nonlinear_disturbance_rejection():
    """Rigid model (RK4, 2 x 0.5 ms) at the upright posture with the cascade (simulation) and
    0.1 N x 50 ms pulses (5.3), here at 0.5 s (x) and 2 s (y): the thesis reports (5.2, Fig 5.6,
    5.7) pendulum deflections up to 3.1 deg, robot joints up to 35 deg (axis 4), Cartesian
    errors below 0.085 mm and 0.71 mm/s, torque deviations below 10.1 Nm."""
    ps = C.pset()
    P = ps.params
    lw, fn = C.law("cascade")
    dl = disturbance.disturbance_law((W.Pulse(0.5, 0.05, 0.1, 0.0), W.Pulse(2.0, 0.05, 0.0, 0.1)))
    x, xc, t = ca.SX.sym("x", 18), ca.SX.sym("xc", 7), ca.SX.sym("t")
    y, xcn = fn(t, xc, ca.vertcat(x, 1), lw.defaults(), ca.DM(0, 1))
    F, _ = dl.function()(t, ca.DM(0, 1), ca.DM(0, 1), dl.defaults(), ca.DM(0, 1))
    xs, us, Fs = ca.SX.sym("xs", 18), ca.SX.sym("us", 7), ca.SX.sym("Fs", 2)
    rhs = ca.Function("rhs", [xs, us, Fs], [system.state_derivative(xs, us, Fs, P, friction=False)])
    h, xx = W.TS / 2, x
    for _ in range(2):
        k1 = rhs(xx, y[:7], F)
        k2 = rhs(xx + h / 2 * k1, y[:7], F)
        k3 = rhs(xx + h / 2 * k2, y[:7], F)
        k4 = rhs(xx + h * k3, y[:7], F)
        xx = xx + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    sim = ca.Function("step", [ca.vertcat(x, xc), t], [ca.vertcat(xx, xcn), y]).mapaccum("sim", 3500)
    q_e = np.r_[ps.q0[:7], 0.0, 0.0]
    X, Y = (np.array(M) for M in sim(np.r_[q_e, np.zeros(16)], (np.arange(3500) * W.TS)[None, :]))
    q8, q9 = np.degrees(np.abs(X[7]).max()), np.degrees(np.abs(X[8]).max())
    robot = np.degrees(np.abs(X[:7] - q_e[:7, None]).max(axis=1))
    e_r = 1e3 * np.abs(Y[15:18]).max()
    e_rd = 1e3 * np.abs(Y[21:24]).max()
    dtau = np.abs(Y[:7] - Y[:7, :1]).max()
    print(f"\ncascade, pulses: max |q8| {q8:.2f} deg, |q9| {q9:.2f} deg, robot {np.array2string(robot, precision=1)} deg,"
          f" |e_r| {e_r:.4f} mm, |e_rd| {e_rd:.3f} mm/s, |dtau| {dtau:.2f} Nm")
    assert 1.0 < q8 < 6.0 and 1.0 < q9 < 6.0
    assert robot.max() < 60 and np.argmax(robot) == 3  # axis 4 moves most, as in Fig 5.6
    assert e_r < 0.2 and e_rd < 2.0
    assert np.degrees(np.abs(X[7:9, -500:]).max()) < 1.5  # settling after the second pulse


# --- supervisor ----------------------------------------------------------------------------------------


def test_supervisor_law_matches_reference():
    lw, fn = C.law("supervisor")
    m = C.model()
    rng = _rng(3)
    q_r0 = C.pset().q0[:7]
    r0_y = m.tool_pose(np.r_[q_r0, 0, 0])[1, 3]
    for i in range(N_RANDOM):
        p = lw.parameter_values(t_force=rng.choice([-1.0, 2.5]), T_f=rng.choice([0.1, 0.05, 0.2]))
        q = np.r_[q_r0 + rng.uniform(-0.01, 0.01, 7), rng.uniform(-0.06, 0.06, 2)]
        r_y = m.tool_pose(q)[1, 3]
        xd = np.array([rng.choice([-1.0, 0.0, 1.0, 49.0, 50.0, 99.0, 100.0, 250.0]),
                       rng.normal(scale=0.005), float(rng.integers(0, 2))])
        u = np.r_[float(rng.integers(0, 2)), q, rng.normal(scale=20, size=7), rng.normal(scale=20, size=7)]
        t = rng.choice([1.0, 2.4995, 2.5, 3.0])
        y, xn = lw.step(t, xd, u, p, fn=fn)
        y_ref, xn_ref = supervisor.reference_step(t, xd, u, laws.unpack(lw.parameters, p), r_y, r0_y)
        C.assert_close(y, y_ref, TOL, f"supervisor y, sample {i}")
        C.assert_close(xn, xn_ref, TOL, f"supervisor xd_next, sample {i}")


def test_supervisor_enable_has_no_feedthrough():
    lw, _ = C.law("supervisor")
    deps = lw.output_dependencies()
    assert deps["enable"] == []
    assert set(deps["tau[1]"]) >= {"tau_su[1]", "tau_cart[1]", "finished", "q_meas[8]", "q_meas[9]"}
    assert np.array_equal(lw.initial_state(), [-1.0, 0.0, 0.0])


# --- sensors -------------------------------------------------------------------------------------------


def test_sensor_law_matches_reference():
    lw, fn = C.law("sensors")
    rng = _rng(4)
    for i in range(N_RANDOM):
        p = lw.parameter_values(quantize=rng.integers(0, 2, 9), q_offset=rng.normal(scale=0.01, size=9),
                                velocity_filter=float(rng.integers(0, 2)), T1=rng.uniform(0.005, 0.05),
                                dt1_exact_zoh=float(rng.integers(0, 2)), encoder_bits=float(rng.choice([12, 14, 16])))
        xd = np.r_[float(rng.integers(0, 2)), rng.normal(scale=50, size=9)]
        u = np.r_[rng.uniform(-4, 4, 9), rng.uniform(-3, 3, 9)]
        y, xn = lw.step(0.0, xd, u, p, fn=fn)
        y_ref, xn_ref = sensors.reference_step(xd, u, laws.unpack(lw.parameters, p))
        C.assert_close(y, y_ref, TOL, f"sensors y, sample {i}")
        C.assert_close(xn, xn_ref, TOL, f"sensors xd_next, sample {i}")


def test_sensor_defaults_are_ideal():
    lw, fn = C.law("sensors")
    rng = _rng(5)
    xd = lw.initial_state()
    for _ in range(3):
        u = np.r_[rng.uniform(-3, 3, 9), rng.uniform(-3, 3, 9)]
        y, xd = lw.step(0.0, xd, u, fn=fn)
        assert np.array_equal(y, u)


# --- disturbance ---------------------------------------------------------------------------------------


def test_disturbance_law_matches_reference():
    lw, fn = C.law("disturbance")
    rng = _rng(6)
    for i in range(N_RANDOM):
        p = lw.parameter_values(t_start=rng.uniform(0, 10, 4), duration=rng.uniform(0, 1, 4),
                                F_x=rng.normal(size=4), F_y=rng.normal(size=4))
        t = rng.uniform(0, 11) if i % 2 else float(rng.integers(0, 11000)) * W.TS
        y, _ = lw.step(t, [], [], p, fn=fn)
        C.assert_close(y, disturbance.reference_force(t, laws.unpack(lw.parameters, p)), TOL, "disturbance")


# --- container -----------------------------------------------------------------------------------------


def test_parameter_names_units_and_defaults_are_complete():
    for name in ("tvlqr", "cascade", "supervisor", "sensors", "disturbance"):
        lw, _ = C.law(name)
        for v in lw.parameters:
            assert v.start is not None and np.isfinite(v.start), (name, v.name)
            assert v.description, (name, v.name)
        names = [v.name for v in lw.parameters + lw.inputs + lw.outputs + lw.states]
        assert len(names) == len(set(names))
    lw, _ = C.law("cascade")
    with pytest.raises(KeyError):
        lw.parameter_values(no_such_parameter=1.0)
    with pytest.raises(ValueError):
        lw.parameter_values(K0=np.ones(5))
    # unused model parameters are pruned: the cascade needs no friction or elastic parameters
    assert not any(v.name.startswith(("fv[", "fc[", "K[", "B[")) for v in lw.parameters)


def test_parameter_checks():
    """Non-physical parameters are rejected with a message naming them (DESIGN.md 4)."""
    for name in ("tvlqr", "cascade", "supervisor", "sensors", "disturbance"):
        lw, _ = C.law(name)
        lw.check_parameters()  # defaults are valid
        assert lw.conditions(), name
    cases = [("cascade", {"B_tilde[3]": -1.0}, "B_tilde\\[3\\]"), ("cascade", {"use_coriolis": 2.0}, "use_coriolis"),
             ("cascade", {"m[4]": -1.0}, "m\\[4\\]"), ("sensors", {"T1": 0.0}, "T1"),
             ("sensors", {"encoder_bits": 0.0}, "encoder_bits"), ("supervisor", {"T_f": 0.0}, "T_f"),
             ("disturbance", {"duration[2]": -0.01}, "duration\\[2\\]"), ("tvlqr", {"t1": -1.0}, "t1"),
             ("sensors", {"T1": float("nan")}, "not finite")]
    for name, over, match in cases:
        lw, _ = C.law(name)
        with pytest.raises(ValueError, match=match):
            lw.check_parameters(lw.parameter_values(**over))
