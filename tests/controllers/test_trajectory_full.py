"""Steps 2 and 3 of the swing-up pipeline at N = 80 (sections 3.2, 3.3) and solver failures."""

import types

import numpy as np
import pytest

from pyfmu_controllers import ik_guess, ocp_full
from pyfmu_controllers.ocp_cartesian import solve_cartesian
from pyfmu_controllers.ocp_common import SolverFailure
from pyfmu_controllers.trajectory import compute_trajectory
from pyfmu_controllers.trajectory_cli import run_trajectory


@pytest.fixture(scope="module")
def guess(pset):
    return ik_guess.convert(solve_cartesian(pset), pset)


@pytest.fixture(scope="module")
def coarse(pset, guess):
    return ocp_full.solve_full(pset, guess, 80)


def test_step2_guess_has_the_thesis_reserve(pset, guess):
    # section 3.2: "the limits of the robot are satisfied with a reserve of at least 24 %"
    assert 0.24 <= ik_guess.limit_reserve(guess, pset) < 0.30
    assert np.all(guess.q[:7, 0] == pset.q0[:7])  # Euler integration (3.19) from (3.22)


def test_step2_guess_follows_the_cartesian_path(pset, guess):
    # the IK guess reproduces the tool velocity of step 1 through the Jacobian (3.15)
    import casadi as ca
    from sip_physics import kinematics
    cart = solve_cartesian(pset)
    q = ca.SX.sym("q", 7)
    J = ca.Function("J", [q], [kinematics.tool_jacobian(q, pset.params.d)])
    for i in range(0, 80, 7):
        zd = np.array(J(guess.q[:7, i])) @ guess.qd[:7, i]
        assert np.abs(zd[:3] - cart.x[7:10, i]).max() < 1e-9
        assert np.abs(zd[3:]).max() < 1e-9


def test_step3_n80_converges_from_the_step2_guess(pset, coarse):
    st = coarse.stats
    assert st.status == "Solve_Succeeded"
    assert st.iterations < 60
    assert st.n_variables == 80 * 34
    assert st.constraint_violation < 1e-8
    r = ik_guess.limit_ratios(coarse.traj, pset)
    for key in ("q", "qd", "tau"):
        assert np.all(r[key] <= 1 + 1e-9), key
    # Table 3.3 / section 3.3.4 with the thesis's robot links: J = 49.72, torque 27 % in axis 2,
    # velocity 37 % in axis 3; ours has the public URDF links 1-6, hence close, not equal
    assert 45 < st.objective < 60
    assert np.argmax(r["tau"]) == 1 and 0.2 < r["tau"][1] < 0.35
    assert np.argmax(r["qd"]) == 2 and 0.25 < r["qd"][2] < 0.5
    xs, xe = ocp_full.boundary_states(pset)
    tr = coarse.traj
    assert np.abs(np.r_[tr.q[:, 0], tr.qd[:, 0]] - xs).max() < 1e-8
    assert np.abs(np.r_[tr.q[:, -1], tr.qd[:, -1]] - xe).max() < 1e-8


def test_forced_failure_raises_with_ipopt_status(pset, guess):
    with pytest.raises(SolverFailure, match="Maximum_Iterations_Exceeded") as e:
        ocp_full.solve_full(pset, guess, 80, ipopt={"max_iter": 1})
    assert e.value.status == "Maximum_Iterations_Exceeded"
    with pytest.raises(SolverFailure, match="cartesian: IPOPT failed with return status Maximum_Iterations_Exceeded"):
        compute_trajectory(pset, 80, ipopt={"max_iter": 1})


def test_cli_failure_exit_code_status_and_no_artifact(tmp_path, capsys):
    out = tmp_path / "traj.npz"
    args = types.SimpleNamespace(stage="full", nodes=80, json=True, out=str(out), quiet=True,
                                 ipopt_options={"max_iter": 1})
    assert run_trajectory(args) == 1
    cap = capsys.readouterr()
    assert "Maximum_Iterations_Exceeded" in cap.err
    import json
    assert json.loads(cap.out)["status"] == "Maximum_Iterations_Exceeded"
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_full_pipeline_reproduces_the_committed_artifact(pset):
    # about 10 s: steps 1-3 with the refinement 80 -> 400 -> 2001
    from pyfmu_controllers.trajectory import load_trajectory
    fresh = compute_trajectory(pset)
    ref = load_trajectory()
    assert [s["n_nodes"] for s in fresh.stages] == [s["n_nodes"] for s in ref.stages] == [80, 80, 80, 400, 2001]
    assert fresh.final_stage()["objective"] == pytest.approx(ref.final_stage()["objective"], abs=1e-6)
    for name in ("q", "qd", "tau"):
        assert np.abs(getattr(fresh, name) - getattr(ref, name)).max() < 1e-5, name
