"""The joint torque controller (4.27) of the elastic plant: off by default (the previous model
exactly), the quasi-static limit (4.28) with B~ = B / (1 + K_tau), its power balance, the
Co-Simulation step with the loop on, and the parameter checks."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from sip_physics import dynamics as dyn
from sip_physics import system
from sip_physics.parameters import symbolic

NAME = "SphericalPendulumRobotElastic"


def _previous_elastic_model(x, tau_m, F_ext, P):
    """The elastic model (4.26) as it was before the torque loop existed (tau = motor torque)."""
    q, qd = x[:9], x[9:18]
    th, thd = x[18:25], x[25:]
    spring = ca.vertcat(*[P.K[i] * (th[i] - q[i]) for i in range(7)])
    qdd = system.forward_dynamics(q, qd, spring, F_ext, P, True)
    thdd = ca.vertcat(*[(tau_m[i] - spring[i]) / P.B[i] for i in range(7)])
    return ca.vertcat(qd, qdd, thd, thdd)


def _random_state(rng, pset):
    x = rng.uniform(-2.0, 2.0, 32)
    x[18:25] = x[:7] + rng.uniform(-0.01, 0.01, 7)
    return x


def _params(plant, **values):
    """The plant's parameter vector: defaults, with ``name -> value`` replaced."""
    names = [v.name for v in plant.defn.parameters]
    p = plant.p_default.copy()
    for name, value in values.items():
        p[names.index(name)] = value
    return p


def _loop(K_tau, zeta, P):
    """Per-joint gains: K_tau and D_tau for damping ratio zeta of the locked-link torque loop
    B e'' + D_tau e' + (1 + K_tau) K e = (1 + K_tau) tau_d."""
    K, B = np.array(P.K, float), np.array(P.B, float)
    kt = np.full(7, float(K_tau))
    return kt, 2.0 * zeta * np.sqrt((1.0 + kt) * K * B)


def _loop_params(plant, kt, dt, **more):
    vals = {f"K_tau[{j}]": kt[j - 1] for j in range(1, 8)}
    vals.update({f"D_tau[{j}]": dt[j - 1] for j in range(1, 8)})
    vals.update(more)
    return vals


def test_zero_gains_give_the_previous_elastic_model_bit_for_bit(plants, pset):
    """K_tau = D_tau = 0 (the FMU defaults): xdot is the previous model's, bit for bit, at 200
    random states and inputs (so tau is the motor torque exactly as before)."""
    plant = plants[NAME]
    d = plant.defn
    assert all(plant.p_default[[v.name for v in d.parameters].index(f"{k}[{j}]")] == 0.0
               for k in ("K_tau", "D_tau") for j in range(1, 8))
    p_phys, P = symbolic()
    x, u = ca.SX.sym("x", 32), ca.SX.sym("u", 9)
    prev = ca.Function("prev", [x, u, p_phys], [_previous_elastic_model(x, u[:7], u[7:], P)])
    none = ca.Function("none", [x, u, p_phys], [system.elastic_state_derivative(x, u[:7], u[7:], P)])
    rng = np.random.default_rng(7)
    for _ in range(200):
        xv, uv = _random_state(rng, pset), rng.uniform(-5, 5, 9)
        ref = np.array(prev(xv, uv, pset.flat())).ravel()
        assert np.array_equal(np.array(plant.f(xv, uv, plant.p_default)).ravel(), ref)
        assert np.array_equal(np.array(none(xv, uv, pset.flat())).ravel(), ref)


def test_power_balance_shows_the_scaled_motor_inertia(pset):
    """Along (4.26) with (4.27), S = T + V + 1/2 e'K e + 1/2 thetad' B~ thetad (e = theta - q,
    B~ = B / (1 + K_tau)) obeys dS/dt = thetad' tau_d - thetad' D_tau/(1 + K_tau) e' exactly:
    the torque loop turns the motor into one of inertia B~ driven by tau_d (4.28). Checked at
    100 random states, gains and inputs to 1e-10 relative to the power terms."""
    P = pset.params
    x, tau_d = ca.SX.sym("x", 32), ca.SX.sym("tau_d", 7)
    kt, dt = ca.SX.sym("kt", 7), ca.SX.sym("dt", 7)
    kts, dts = ca.vertsplit(kt), ca.vertsplit(dt)
    f = system.elastic_state_derivative(x, tau_d, ca.SX.zeros(2), P, friction=False, K_tau=kts, D_tau=dts)
    q, qd, th, thd = x[:9], x[9:18], x[18:25], x[25:]
    Bt = system.torque_controlled_motor_inertia(P, kts)
    S = system.energy(q, qd, P)
    for i in range(7):
        S += 0.5 * P.K[i] * (th[i] - q[i]) ** 2 + 0.5 * Bt[i] * thd[i] ** 2
    dS = ca.jacobian(S, x) @ f
    port = ca.dot(thd, tau_d)
    loss = sum(thd[i] * dts[i] / (1 + kts[i]) * (thd[i] - qd[i]) for i in range(7))
    F = ca.Function("F", [x, tau_d, kt, dt], [dS, port, loss])
    rng = np.random.default_rng(3)
    for _ in range(100):
        xv = _random_state(rng, pset)
        dSv, portv, lossv = (float(v) for v in F(xv, rng.uniform(-20, 20, 7), rng.uniform(0, 50, 7),
                                                  rng.uniform(0, 500, 7)))
        assert abs(dSv - (portv - lossv)) <= 1e-10 * max(1.0, abs(portv), abs(lossv))


def _step_response(plant, pset, kt, dt, h_int, delta, t_end=0.04):
    """From rest at q0 (motors at the rest angles), hold tau_d = g_r(q0) + delta; return the
    final state, the spring torque and the link accelerations there."""
    P = pset.params
    qs = ca.SX.sym("q", 9)
    g = np.array(ca.Function("g", [qs], [system.gravity_vector(qs, P)])(pset.q0)).ravel()[:7]
    tau_d = g + delta
    fmu = plant.slave(params=_loop_params(plant, kt, dt, h_int=h_int))
    d = plant.defn
    fmu.setReal(plant.vrs(d.inputs[:7]), list(tau_d))
    n = int(round(t_end / 1e-3))
    for k in range(n):
        fmu.doStep(k * 1e-3, 1e-3)
    x = np.array(fmu.getReal(plant.vrs(d.states)))
    fmu.terminate(); fmu.freeInstance()
    u = np.r_[tau_d, 0.0, 0.0]
    xdot = np.array(plant.f(x, u, _params(plant, **_loop_params(plant, kt, dt)))).ravel()
    spring = np.array(P.K) * (x[18:25] - x[:7])
    return x, u, tau_d, spring, xdot


def _quasi_static_qdd(x, u, P, Bt):
    """Link accelerations of the rigid model with D~ = D + diag(B~, 0, 0), input tau_d (4.28)."""
    q, qd = ca.SX.sym("q", 9), ca.SX.sym("qd", 9)
    tau = ca.SX.sym("tau", 7)
    Dt = dyn.composite_mass_matrix(system.joints(q, P)) + ca.diag(ca.vertcat(*Bt, 0, 0))
    rhs = system.input_map(tau) - system.bias_forces(q, qd, None, P)
    return np.array(ca.Function("a", [q, qd, tau], [ca.solve(Dt, rhs)])(x[:9], x[9:18], u[:7])).ravel()


def test_spring_torque_tracks_tau_d_with_an_error_like_one_over_one_plus_K_tau(plants, pset):
    """A constant desired torque step (2, -2, 1, 1, 0.5, 0.2, 0.1 N m over gravity) at the rest
    posture q0, K_tau = 10, 100, 1000, D_tau for damping 0.7, 40 ms of Co-Simulation. After
    the fast transient the spring torque K (theta - q) equals tau_d up to the quasi-static
    error B~ qdd = B qdd / (1 + K_tau) (4.27-4.28): the error shrinks like 1 / (1 + K_tau)
    (10x per decade of K_tau at large K_tau), and the link accelerations are those of the rigid
    model with D~ = D + diag(B / (1 + K_tau)), the better the larger K_tau."""
    plant = plants[NAME]
    P = pset.params
    B = np.array(P.B)
    delta = np.array([2.0, -2.0, 1.0, 1.0, 0.5, 0.2, 0.1])
    errs, scaled, qs_dev = [], [], []
    for K_tau, h_int in ((10.0, 1e-4), (100.0, 5e-5), (1000.0, 1e-5)):
        kt, dt = _loop(K_tau, 0.7, P)
        x, u, tau_d, spring, xdot = _step_response(plant, pset, kt, dt, h_int, delta)
        err = tau_d - spring
        Bt = B / (1.0 + K_tau)
        # quasi-static: the motor-link oscillation has died out, so tau_d - spring = B~ qdd
        # (exactly (1 + K_tau)(tau_d - spring) = B thetadd + D_tau (thetad - qd))
        np.testing.assert_allclose(err, Bt * xdot[9:16], rtol=0, atol=0.01 * np.abs(err).max())
        # and the links follow the rigid model (4.28) with D~ = D + diag(B~)
        qdd_qs = _quasi_static_qdd(x, u, P, list(Bt))
        qs_dev.append(np.abs(xdot[9:18] - qdd_qs).max() / np.abs(qdd_qs).max())
        errs.append(np.abs(err).max())
        scaled.append((1.0 + K_tau) * err)
    assert qs_dev[0] < 5e-3 and qs_dev[0] > qs_dev[1] > qs_dev[2]
    assert errs[0] > errs[1] > errs[2]
    assert 8.0 < errs[1] / errs[2] < 10.5  # ~ 1001 / 101 once 1 + K_tau >> B_j / D_jj
    # (1 + K_tau) * error converges to B qdd (10 %: joint 7 with B_7 / D_77 ~ 50 still moves)
    np.testing.assert_allclose(scaled[1], scaled[2], rtol=0, atol=0.1 * np.abs(scaled[2]).max())
    assert np.abs(delta).max() / errs[2] > 100  # K_tau = 1000 tracks the step to < 1 %


def test_default_h_int_is_accurate_with_the_loop_on(plants, pset):
    """K_tau = 10, D_tau for damping 0.7 (the experiment scenario's values): 0.3 s of CS at the
    default h_int = 1e-4 s under a sampled, steppy torque law agree with CVODE (1e-12) on the
    same model to 1e-8 rad; the loop's fast modes (up to ~1750 rad/s) are resolved."""
    plant = plants[NAME]
    d = plant.defn
    P = pset.params
    kt, dt = _loop(10.0, 0.7, P)
    p = _params(plant, **_loop_params(plant, kt, dt))
    ode = ca.substitute(d.xdot, d.p, ca.DM(p))
    step = ca.integrator("ref", "cvodes", {"x": d.x, "p": d.u, "ode": ode}, 0, 1e-3,
                         {"abstol": 1e-12, "reltol": 1e-12})
    qs = ca.SX.sym("q", 9)
    g = np.array(ca.Function("g", [qs], [system.gravity_vector(qs, P)])(pset.q0)).ravel()[:7]
    rng = np.random.default_rng(5)
    fmu = plant.slave(params=_loop_params(plant, kt, dt))
    assert fmu.getReal([plant.vr["h_int"]])[0] == pytest.approx(1e-4)
    x0 = np.array(fmu.getReal(plant.vrs(d.states)))
    xr, worst = x0.copy(), 0.0
    tau = g.copy()
    for k in range(300):
        if k % 20 == 0:  # a new random torque step every 20 ms
            tau = g + rng.uniform(-3, 3, 7)
        u = np.r_[tau, 0.0, 0.0]
        fmu.setReal(plant.vrs(d.inputs), list(u))
        fmu.doStep(k * 1e-3, 1e-3)
        xr = np.array(step(x0=xr, p=u)["xf"]).ravel()
        worst = max(worst, np.abs(np.array(fmu.getReal(plant.vrs(d.states[:9]))) - xr[:9]).max())
    fmu.terminate(); fmu.freeInstance()
    assert np.ptp(xr[:7] - x0[:7]) > 1e-3  # the links really moved
    assert worst < 1e-8


def test_torque_loop_parameters_are_described_in_the_model_description(plants):
    md = {v.name: v for v in plants[NAME].md.modelVariables}
    for j in range(1, 8):
        assert md[f"K_tau[{j}]"].causality == "parameter" and float(md[f"K_tau[{j}]"].start) == 0.0
        assert md[f"D_tau[{j}]"].unit == "N.m.s/rad" and float(md[f"D_tau[{j}]"].start) == 0.0
        assert "tau_d" in md[f"tau[{j}]"].description and "4.27" in md[f"K_tau[{j}]"].description
