"""Step 1 of the swing-up pipeline reproduces Table 3.2 and the description of section 3.1.4."""

import numpy as np
import pytest

from pyfmu_controllers.ocp_cartesian import boundary_states, solve_cartesian, start_tool_position


@pytest.fixture(scope="module")
def cart(pset):
    return solve_cartesian(pset)


def test_start_position_is_the_robot_tool_at_3_22(pset):
    # the robot kinematics (checked against Pinocchio in tests/model) at (3.22): axes 1, 4
    # and 6 are vertical, the flange lies in the base plane z0 = 0 with the orientation (2.3)
    # of the pendulum model, so that step 2 can convert the Cartesian solution directly
    import casadi as ca
    from sip_physics import system
    assert start_tool_position(pset) == pytest.approx([0.76216, 0.005, 0.0], abs=1e-5)
    R = np.array(ca.DM(system.tool_pose(pset.q0[:7].tolist(), pset.params)[:3, :3]))
    assert np.abs(R - [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]).max() < 1e-12


def test_table_3_2(cart):
    st = cart.stats
    assert st.status == "Solve_Succeeded"
    assert st.objective == pytest.approx(34.0357, abs=0.01)
    assert st.n_variables == 1040 == 13 * 80
    assert st.constraint_violation < 1e-8


def test_initial_and_final_conditions(cart):
    xs, xe = boundary_states(cart.r0)
    assert np.abs(cart.x[:, 0] - xs).max() < 1e-8  # (3.9)
    assert np.abs(cart.x[:, -1] - xe).max() < 1e-8  # (3.10)


def test_trajectory_as_described_in_3_1_4(cart):
    # |r - r0| about 0.1 m and |rdot| about 0.5 m/s, swing-up in y (Fig. 3.1), no x motion
    # (R_p weights rdd_x by 100), q9 stays 0, q8 from pi to 0
    assert 0.05 < cart.r_deviation().max() < 0.2
    assert 0.3 < cart.rdot_max().max() < 0.7
    assert cart.r_deviation()[0] < 1e-6 and cart.rdot_max()[0] < 1e-6
    assert cart.q9_max() < 1e-3
    assert cart.x[0, 0] == pytest.approx(np.pi) and abs(cart.x[0, -1]) < 1e-8


def test_collocation_residual_recomputed(cart, pset):
    # trapezoidal defects (3.11) from the model's f_p, independently of the NLP
    import casadi as ca
    from sip_physics import pendulum
    x, u = ca.SX.sym("x", 10), ca.SX.sym("u", 3)
    f = ca.Function("f", [x, u], [pendulum.state_derivative(x, u, ca.SX.zeros(2), pset.params)])
    F = np.array(f.map(cart.t.size)(cart.x, cart.u))
    h = np.diff(cart.t)
    defect = cart.x[:, 1:] - cart.x[:, :-1] - h / 2 * (F[:, 1:] + F[:, :-1])
    assert np.abs(defect).max() < 1e-8
