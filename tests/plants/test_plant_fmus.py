"""The three plant FMUs against the CasADi models they were generated from (issue 3)."""

from __future__ import annotations

import ctypes

import casadi as ca
import numpy as np
import pytest
from fmpy import simulate_fmu

from sip_physics import system
from sip_plants.plants import PLANTS
from fmu_build.validate import validate_fmu

NAMES = list(PLANTS)


def _gravity(q, P):
    """Robot gravity torques g_s[:7] at q (eq. 2.38)."""
    qs = ca.SX.sym("q", 9)
    return np.array(ca.Function("g", [qs], [system.gravity_vector(qs, P)])(q)).ravel()[:7]


def _random_state(plant, rng):
    n = plant.defn.x.numel()
    x = rng.uniform(-2.0, 2.0, n)
    if plant.defn.name == "SphericalPendulumRobotElastic":
        x[18:25] = x[:7] + rng.uniform(-0.01, 0.01, 7)  # realistic spring deflections
    return x


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_and_project_validation_report_nothing(plant_fmus, name):
    assert validate_fmu(plant_fmus[name]) == []


@pytest.mark.parametrize("name", NAMES)
def test_derivatives_equal_casadi_model(plants, name):
    """fmi2GetDerivatives equals the CasADi function at 100 random states (1e-12 relative)."""
    plant = plants[name]
    fmu = plant.model()
    rng = np.random.default_rng(1)
    n = plant.defn.x.numel()
    u_vr = plant.vrs(plant.defn.inputs)
    worst = 0.0
    for _ in range(100):
        x = _random_state(plant, rng)
        u = rng.uniform(-5, 5, plant.defn.u.numel())
        fmu.setReal(u_vr, list(u))
        fmu.setContinuousStates((ctypes.c_double * n)(*x), n)
        dx_buf = (ctypes.c_double * n)()
        fmu.getDerivatives(dx_buf, n)
        dx = np.array(dx_buf)
        ref = np.array(plant.f(x, u, plant.p_default)).ravel()
        worst = max(worst, np.max(np.abs(dx - ref) / np.maximum(1.0, np.abs(ref))))
    fmu.terminate(); fmu.freeInstance()
    assert worst < 1e-12


@pytest.mark.parametrize("name", NAMES)
def test_directional_derivatives_equal_casadi_jacobian(plants, name):
    plant = plants[name]
    d = plant.defn
    fmu = plant.model()
    J = ca.Function("J", [d.x, d.u, d.p], [ca.jacobian(d.xdot, ca.vertcat(d.x, d.u))])
    rng = np.random.default_rng(2)
    n, m = d.x.numel(), d.u.numel()
    der_vr = [plant.vr[f"der({v.name})"] for v in d.states]
    known_vr = plant.vrs(d.states) + plant.vrs(d.inputs)
    for _ in range(10):
        x, u = _random_state(plant, rng), rng.uniform(-5, 5, m)
        fmu.setReal(plant.vrs(d.inputs), list(u))
        fmu.setContinuousStates((ctypes.c_double * n)(*x), n)
        seed = rng.standard_normal(n + m)
        dd = np.array(fmu.getDirectionalDerivative(der_vr, known_vr, list(seed)))
        ref = np.array(J(x, u, plant.p_default)) @ seed
        np.testing.assert_allclose(dd, ref, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(ref).max()))
    fmu.terminate(); fmu.freeInstance()


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_simulates_model_exchange_and_co_simulation(plant_fmus, plants, name):
    """Both interfaces run 0.5 s in fmpy (CVODE for ME, 1 ms steps for CS) and agree."""
    kw = dict(stop_time=0.5, output_interval=1e-3, output=[plants[name].defn.states[0].name])
    me = simulate_fmu(str(plant_fmus[name]), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10, **kw)
    cs = simulate_fmu(str(plant_fmus[name]), fmi_type="CoSimulation", step_size=1e-3, **kw)
    key = plants[name].defn.states[0].name
    assert len(cs) == 501 and len(me) >= 501
    np.testing.assert_allclose(np.interp(cs["time"], me["time"], me[key]), cs[key], atol=1e-6)


class _TrackingLaw:
    """A sampled torque law used identically on the FMU and on the reference: inverse-dynamics
    feedforward of the smooth motion q_r(t) = q0 + a sin(w t) (pendulum hanging) plus PD on
    the robot joints. The open-loop system is strongly unstable (errors grow ~e^(9 t)), so both
    runs are compared in closed loop, each law fed by its own simulation's state."""

    def __init__(self, pset, amplitude=0.2):
        qs, qds, qdds = (ca.SX.sym(n, 9) for n in ("q", "qd", "qdd"))
        self.inv = ca.Function("id", [qs, qds, qdds], [system.inverse_dynamics(qs, qds, qdds, None, pset.params)])
        self.w = 2 * np.pi * np.array([0.5, 0.7, 0.6, 0.9, 0.8, 1.1, 1.3, 0, 0])
        self.a = amplitude * np.r_[np.ones(7), 0, 0]
        self.q0 = pset.q0
        self.kp = np.array([400, 400, 200, 200, 100, 30, 30.0])
        self.kd = np.array([40, 40, 20, 20, 10, 3, 3.0])

    def __call__(self, t, q, qd):
        a, w = self.a, self.w
        qr, qdr, qddr = self.q0 + a * np.sin(w * t), a * w * np.cos(w * t), -a * w**2 * np.sin(w * t)
        tau = np.array(self.inv(qr, qdr, qddr)).ravel()[:7] + self.kp * (qr[:7] - q[:7]) + self.kd * (qdr[:7] - qd[:7])
        return np.r_[tau, 0.0, 0.0]


def test_rigid_co_simulation_matches_tight_reference(plants, pset):
    """2 s of CS at 1 ms under a non-trivial sampled torque law, against CVODE at 1e-12 on
    the CasADi model with the same law and zero-order hold: |q error| < 1e-6 rad."""
    plant = plants["SphericalPendulumRobot"]
    d = plant.defn
    ode = ca.substitute(d.xdot, d.p, ca.DM(plant.p_default))
    step = ca.integrator("ref", "cvodes", {"x": d.x, "p": d.u, "ode": ode}, 0, 1e-3, {"abstol": 1e-12, "reltol": 1e-12})
    law = _TrackingLaw(pset)
    fmu = plant.slave()
    tau_vr, q_vr, qd_vr = plant.vrs(d.inputs), plant.vrs(d.states[:9]), plant.vrs(d.states[9:])
    xr = np.r_[pset.q0, pset.qd0]
    q, qd = xr[:9], xr[9:]
    worst, ref_q = 0.0, []
    for k in range(2000):
        t = k * 1e-3
        fmu.setReal(tau_vr, list(law(t, q, qd)))
        fmu.doStep(t, 1e-3)
        q, qd = np.array(fmu.getReal(q_vr)), np.array(fmu.getReal(qd_vr))
        xr = np.array(step(x0=xr, p=law(t, xr[:9], xr[9:]))["xf"]).ravel()
        worst = max(worst, np.abs(q - xr[:9]).max())
        ref_q.append(xr[:9])
    fmu.terminate(); fmu.freeInstance()
    travel = np.ptp(np.array(ref_q), axis=0)
    assert travel[:7].min() > 0.1 and travel[7] > 0.05, f"the motion must be non-trivial: {travel}"
    assert worst < 1e-6


def test_elastic_plant_approaches_rigid_plus_rotor_inertia(plants, pset):
    """Limit of (4.26): as K grows, the elastic link motion approaches the rigid system with B
    added to the diagonal of D; the difference shrinks monotonically over K x 1, 10, 100."""
    el = plants["SphericalPendulumRobotElastic"]
    P = pset.params
    q, qd = ca.SX.sym("q", 9), ca.SX.sym("qd", 9)
    tau = ca.SX.sym("tau", 7)
    D = system.dyn.composite_mass_matrix(system.joints(q, P)) + ca.diag(ca.vertcat(*P.B, 0, 0))
    rhs = system.input_map(tau) - system.bias_forces(q, qd, None, P)
    ode = ca.vertcat(qd, ca.solve(D, rhs))
    xs = ca.vertcat(q, qd)
    ref_step = ca.integrator("rb", "cvodes", {"x": xs, "p": tau, "ode": ode}, 0, 1e-3, {"abstol": 1e-11, "reltol": 1e-11})
    g0 = _gravity(pset.q0, P)
    n_steps = 300
    inputs = [g0 + 5.0 * np.sin(2 * np.pi * 2 * k * 1e-3 + np.arange(7)) for k in range(n_steps)]
    xr, ref = np.r_[pset.q0, pset.qd0], []
    for uk in inputs:
        xr = np.array(ref_step(x0=xr, p=uk)["xf"]).ravel()
        ref.append(xr[:9])
    errors = []
    tau_vr = el.vrs(el.defn.inputs[:7])
    q_vr = el.vrs(el.defn.states[:9])
    for scale in (1, 10, 100):
        params = {f"K[{j}]": P.K[j - 1] * scale for j in range(1, 8)}
        params["h_int"] = 1e-4 / np.sqrt(scale)
        fmu = el.slave(params=params)
        err = 0.0
        for k, uk in enumerate(inputs):
            fmu.setReal(tau_vr, list(uk))
            fmu.doStep(k * 1e-3, 1e-3)
            err = max(err, np.abs(np.array(fmu.getReal(q_vr)) - ref[k]).max())
        fmu.terminate(); fmu.freeInstance()
        errors.append(err)
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.05 * errors[0]
