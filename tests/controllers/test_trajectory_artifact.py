"""The committed N = 2001 swing-up trajectory (pyfmu_controllers/data), checked independently
of the NLP that produced it: the model's inverse and forward dynamics, collocation, Table A.1
bounds, the conditions (3.26) and the shape of the motion described in section 3.3.4."""

import casadi as ca
import numpy as np
import pytest

from sip_physics import system
from pyfmu_controllers.ocp_full import reference_torque
from pyfmu_controllers.trajectory import load_trajectory


@pytest.fixture(scope="module")
def traj():
    return load_trajectory()


def test_for_the_default_parameters_on_the_1ms_grid(traj, pset):
    assert traj.param_hash == pset.hash()
    assert traj.n == 2001
    assert np.abs(np.diff(traj.t) - 1e-3).max() < 1e-12 and traj.t[0] == 0 and traj.t[-1] == 2.0
    final = traj.final_stage()
    assert final["status"] == "Solve_Succeeded" and final["n_nodes"] == 2001
    assert final["n_variables"] == 2001 * 34  # optimized at this resolution, not interpolated


def test_equations_of_motion_at_every_node(traj, pset):
    q, qd, qdd = (ca.SX.sym(n, 9) for n in ("q", "qd", "qdd"))
    tau = ca.SX.sym("tau", 7)
    P = pset.params
    inv = ca.Function("id", [q, qd, qdd], [system.inverse_dynamics(q, qd, qdd, None, P)]).map(traj.n)
    res = np.array(inv(traj.q, traj.qd, traj.qdd)) - np.vstack([traj.tau, np.zeros((2, traj.n))])
    assert np.abs(res).max() < 1e-8  # N m
    # the same through the forward dynamics (2.43): qdd = D^-1 (tau_s - C qd - g)
    fwd = ca.Function("fd", [q, qd, tau], [system.forward_dynamics(q, qd, tau, ca.SX.zeros(2), P)]).map(traj.n)
    assert np.abs(np.array(fwd(traj.q, traj.qd, traj.tau)) - traj.qdd).max() < 1e-6


def test_trapezoidal_collocation(traj):
    h = np.diff(traj.t)
    dq = traj.q[:, 1:] - traj.q[:, :-1] - h / 2 * (traj.qd[:, 1:] + traj.qd[:, :-1])
    dqd = traj.qd[:, 1:] - traj.qd[:, :-1] - h / 2 * (traj.qdd[:, 1:] + traj.qdd[:, :-1])
    assert np.abs(dq).max() < 1e-8 and np.abs(dqd).max() < 1e-8


def test_limits_of_table_a1(traj, pset):
    assert np.all(np.abs(traj.q[:7]) <= pset.q_limit[:, None])
    assert np.all(np.abs(traj.qd[:7]) <= pset.qd_limit[:, None])
    assert np.all(np.abs(traj.tau) <= pset.tau_limit[:, None])
    r = traj.limit_ratios(pset)
    # section 3.3.4: velocities keep more than 50 % reserve, the largest torque is in axis 2
    assert r["qd"].max() < 0.5
    assert np.argmax(r["tau"]) == 1 and 0.2 < r["tau"][1] < 0.35


def test_start_and_end_postures_3_26(traj, pset):
    qr0 = pset.q0[:7]
    assert np.abs(traj.q[:7, 0] - qr0).max() < 1e-8 and np.abs(traj.q[:7, -1] - qr0).max() < 1e-8
    assert np.abs(traj.q[7:, 0] - [np.pi, 0]).max() < 1e-8  # hanging (2.24b)
    assert np.abs(traj.q[7:, -1]).max() < 1e-8  # upright (2.24a)
    assert np.abs(traj.qd[:, 0]).max() < 1e-8 and np.abs(traj.qd[:, -1]).max() < 1e-8


def test_swing_up_through_axis_8(traj):
    # weights 1e3 on q9 and qd9 (3.30a): q9 stays near zero, q8 goes from pi to 0
    assert np.abs(traj.q[8]).max() < np.radians(2.0)
    assert np.ptp(traj.q[7]) > 3.0


def test_smooth_end(traj, pset):
    # R_s = 1e3 I for t > 1.95 s (3.30b): the torque settles at u_r (3.32) in the last 50 ms
    u_r = reference_torque(pset)
    dev = np.abs(traj.tau - u_r[:, None])
    late = traj.t > 1.95 + 1e-9
    assert late.sum() == 50
    assert dev[:, late].max() < 0.01 * dev.max()
