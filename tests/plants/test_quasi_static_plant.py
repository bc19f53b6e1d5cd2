"""The quasi-static plant (4.28) is the K -> infinity limit of the elastic plant (4.26)-(4.27)
and runs at 1 ms fixed steps (issue 12, item 5).

The elastic reference is integrated by CVODES (CasADi) from the same physics module the elastic
FMU is generated from, with the joint stiffnesses K scaled by s; the quasi-static solution is
the SphericalPendulumRobotQuasiStatic FMU in Co-Simulation with one RK4 step per 1 ms.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from fmpy import simulate_fmu

from sip_physics import singular_perturbation as sp
from sip_physics import system
from sip_physics.parameters import load_parameter_set

NAME = "SphericalPendulumRobotQuasiStatic"
T_END, DT = 0.3, 1e-3
# joint torques: gravity hold at q0 plus an offset that moves robot and pendulum (0.2 rad in 0.3 s)
OFFSET = np.array([2.0, -1.5, 1.0, 1.0, -0.5, 0.5, 0.3])


@pytest.fixture(scope="module")
def pset():
    return load_parameter_set()


def _tau_d(pset):
    qs = ca.SX.sym("q", 9)
    g = np.array(ca.Function("g", [qs], [system.gravity_vector(qs, pset.params)])(pset.q0)).ravel()
    return g[:7] + OFFSET


def _elastic_reference(pset, scale, K_tau, damping_ratio, n_out):
    """q(t) of the elastic system with K -> scale K, motors at rest angles, by CVODES."""
    P = dataclasses.replace(pset.params, K=[k * scale for k in pset.params.K])
    # the torque loop's damping for a fixed damping ratio of the joint mode (it scales with sqrt(K))
    D_tau = [2 * damping_ratio * np.sqrt(P.K[i] * P.B[i] * (1 + K_tau)) for i in range(7)]
    x = ca.SX.sym("x", 32)
    f = system.elastic_state_derivative(x, _tau_d(pset), [0.0, 0.0], P, K_tau=[K_tau] * 7, D_tau=D_tau)
    theta0 = np.array(ca.evalf(system.elastic_rest_motor_angles(ca.DM(pset.q0), P))).ravel()
    x0 = np.concatenate([pset.q0, pset.qd0, theta0, pset.qd0[:7]])
    grid = np.linspace(0, T_END, n_out + 1)[1:]
    F = ca.integrator("F", "cvodes", {"x": x, "ode": f}, 0.0, grid,
                      {"abstol": 1e-10, "reltol": 1e-10, "max_num_steps": 10**6})
    return np.array(F(x0=x0)["xf"])[:9]


def _quasi_static_fmu(plant, pset, K_tau, n_out):
    d = plant.defn
    fmu = plant.slave(params={f"K_tau[{j}]": K_tau for j in range(1, 8)})
    fmu.setReal(plant.vrs(d.inputs[:7]), list(_tau_d(pset)))
    q_vr = plant.vrs(d.states[:9])
    every = round(T_END / DT) // n_out
    out = []
    for k in range(round(T_END / DT)):
        fmu.doStep(k * DT, DT)
        if (k + 1) % every == 0:
            out.append(fmu.getReal(q_vr))
    fmu.terminate(); fmu.freeInstance()
    return np.array(out).T


@pytest.mark.parametrize("K_tau, damping_ratio, order", [
    (0.0, 0.0, 1.0),   # motor torque input, undamped joint modes: error O(1/K)
    (10.0, 0.7, 0.5),  # joint torque loop (4.27) with D_tau ~ sqrt(K): error O(1/sqrt(K))
])
def test_error_to_elastic_plant_shrinks_with_the_expected_order_in_K(plants, pset, K_tau, damping_ratio, order):
    _convergence(plants, pset, K_tau, damping_ratio, order, (1, 4, 16))


@pytest.mark.slow
@pytest.mark.parametrize("K_tau, damping_ratio, order", [(0.0, 0.0, 1.0), (10.0, 0.7, 0.5)])
def test_the_order_holds_up_to_256_times_the_stiffness(plants, pset, K_tau, damping_ratio, order):
    _convergence(plants, pset, K_tau, damping_ratio, order, (1, 4, 16, 64, 256))


def _convergence(plants, pset, K_tau, damping_ratio, order, scales):
    n_out = 30
    q_red = _quasi_static_fmu(plants[NAME], pset, K_tau, n_out)
    motion = np.abs(q_red - pset.q0[:, None]).max()
    assert motion > 0.1  # the test motion is not trivial
    errors = [np.abs(_elastic_reference(pset, s, K_tau, damping_ratio, n_out) - q_red).max()
              for s in scales]
    observed = [np.log(errors[i] / errors[i + 1]) / np.log(scales[i + 1] / scales[i])
                for i in range(len(scales) - 1)]
    print(f"K_tau = {K_tau}: motion {motion:.3g} rad, errors {errors}, orders {observed}")
    assert errors[0] < 0.02 * motion  # already close at the nominal stiffness
    assert all(abs(o - order) < 0.15 for o in observed), (errors, observed)


def test_quasi_static_model_is_the_rigid_model_with_the_modified_mass_matrix(pset):
    """(4.28) against an independent assembly: D~ qdd + C qd + g = tau_d (Lagrangian route)."""
    P = pset.params
    x = ca.SX.sym("x", 18)
    tau = ca.SX.sym("tau", 7)
    K_tau = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    qdd = sp.quasi_static_state_derivative(x, tau, [0.0, 0.0], P, K_tau)[9:]
    q, qd = x[:9], x[9:]
    residual = (sp.modified_mass_matrix(q, P, K_tau) @ qdd + system.coriolis_matrix(q, qd, P) @ qd
                + system.gravity_vector(q, P) - system.input_map(tau))
    f = ca.Function("r", [x, tau], [residual, qdd])
    rng = np.random.default_rng(4)
    for _ in range(3):
        r, a = f(rng.uniform(-1, 1, 18), rng.uniform(-5, 5, 7))
        assert float(ca.norm_inf(r)) < 1e-10 * max(1.0, float(ca.norm_inf(a)))


def test_explicit_euler_at_1ms_stays_bounded_where_the_elastic_plant_diverges(plant_fmus, pset):
    """Model Exchange with fixed 1 ms explicit Euler (what a simple fixed-step importer does)."""
    start = {f"tau[{j + 1}]": float(v) for j, v in enumerate(_tau_d(pset))}
    kw = dict(fmi_type="ModelExchange", stop_time=1.0, output_interval=DT, start_values=start,
              output=["q[1]", "q[8]"])
    euler = simulate_fmu(str(plant_fmus[NAME]), solver="Euler", step_size=DT, **kw)
    cvode = simulate_fmu(str(plant_fmus[NAME]), solver="CVode", relative_tolerance=1e-10, **kw)
    assert np.isfinite(euler["q[8]"]).all() and len(euler) == len(cvode) == 1001
    # first-order global error of Euler at 1 ms over 1 s of about 1 rad of pendulum motion
    assert np.abs(euler["q[8]"] - cvode["q[8]"]).max() < 0.1
    assert np.abs(euler["q[1]"] - cvode["q[1]"]).max() < 0.02
    with pytest.raises(Exception, match="failed"):  # the stiff elastic plant blows up to NaN
        simulate_fmu(str(plant_fmus["SphericalPendulumRobotElastic"]), solver="Euler", step_size=DT, **kw)
