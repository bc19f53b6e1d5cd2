"""Offline gain designs: TVLQR (4.1-4.8) and the cascade's outer LQRs (4.9-4.16).

Every number is checked against an independent computation (scipy, python-control) or a
thesis figure; eigenvalue magnitudes are printed (run with -s to see them).
"""

from __future__ import annotations

import casadi as ca
import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from sip_physics import system
from pyfmu_controllers import cascade_design as cd
from pyfmu_controllers import tvlqr
from pyfmu_controllers import weights as W

from . import common as C

TS = W.TS


# --- TVLQR -----------------------------------------------------------------------------------------


def test_weights_are_the_thesis_values():
    Q, R = W.TVLQR_SIMULATION.Q, W.TVLQR_SIMULATION.R
    assert np.array_equal(np.diag(Q), [1] * 7 + [100, 100] + [0.1] * 9) and np.array_equal(R, 0.01 * np.eye(7))
    Q, R = W.TVLQR_EXPERIMENT.Q, W.TVLQR_EXPERIMENT.R
    assert np.array_equal(np.diag(Q), [1] * 7 + [1e-5, 1e-2] + [0.1] * 7 + [1e-6, 1e-4])
    assert np.array_equal(R, 1e-3 * np.eye(7))
    assert np.allclose(W.CALIBRATION_OFFSETS, np.radians([-0.2, 0.3, 0.1, -0.3, 0.2, 0.1, 0.2, 0.1, -0.2]))


def test_linearization_along_trajectory_matches_single_calls():
    t, x_d, u_d, d = C.demo()
    lin = system.linearization(C.pset().params)
    for k in (0, 777, len(t) - 1):
        A, B = (np.array(m) for m in lin(x_d[k], u_d[k]))
        A_all, B_all = tvlqr.linearize_along(x_d[[k]], u_d[[k]], C.pset())
        assert np.array_equal(A_all[0], A) and np.array_equal(B_all[0], B)
        # the stored ZOH matrices come from these A, B
        Phi, Gamma = tvlqr.zoh(A, B, TS)
        assert np.allclose(d.Phi[k], Phi, rtol=0, atol=1e-14) and np.allclose(d.Gamma[k], Gamma, rtol=0, atol=1e-14)


@pytest.mark.parametrize("k", [0, 1000, 2000])
def test_zoh_equals_cont2discrete_and_c2d(k):
    t, x_d, u_d, d = C.demo()
    A, B = tvlqr.linearize_along(x_d[[k]], u_d[[k]], C.pset())
    A, B = A[0], B[0]
    Phi, Gamma = tvlqr.zoh(A, B, TS)
    Phi_s, Gamma_s, *_ = scipy.signal.cont2discrete((A, B, np.eye(18), np.zeros((18, 7))), TS, method="zoh")
    sysd = control.c2d(control.ss(A, B, np.eye(18), np.zeros((18, 7))), TS, method="zoh")
    for P_ref, G_ref in ((Phi_s, Gamma_s), (sysd.A, sysd.B)):
        assert np.abs(Phi - P_ref).max() <= 1e-12 * np.abs(P_ref).max()
        assert np.abs(Gamma - G_ref).max() <= 1e-12 * np.abs(G_ref).max()


def test_backward_recursion_recomputed_at_chosen_nodes():
    """K_k and P_k from P_{k+1} with scipy.linalg.solve / an explicit inverse (4.2b-c)."""
    t, x_d, u_d, d = C.demo()
    Q, R = W.TVLQR_SIMULATION.Q, W.TVLQR_SIMULATION.R
    N = d.N
    assert d.K.shape == (N, 7, 18) and d.P.shape == (N, 18, 18)
    for k in (0, 1, 500, 1234, N - 3, N - 2):
        Phi, G, Pn = d.Phi[k], d.Gamma[k], d.P[k + 1]
        K_ref = -scipy.linalg.solve(R + G.T @ Pn @ G, G.T @ Pn @ Phi)
        assert np.abs(d.K[k] - K_ref).max() <= 1e-9 * np.abs(K_ref).max(), k
        S_inv = np.linalg.inv(R + G.T @ Pn @ G)
        P_ref = Q + Phi.T @ Pn @ Phi - (G.T @ Pn @ Phi).T @ S_inv @ (G.T @ Pn @ Phi)
        assert np.abs(d.P[k] - P_ref).max() <= 1e-9 * np.abs(P_ref).max(), k


def test_terminal_gain_is_the_stationary_dlqr_solution():
    t, x_d, u_d, d = C.demo()
    Q, R = W.TVLQR_SIMULATION.Q, W.TVLQR_SIMULATION.R
    K, S, E = control.dlqr(d.Phi[-1], d.Gamma[-1], Q, R)
    assert np.allclose(d.K[-1], -K, rtol=1e-10, atol=1e-10)  # thesis sign (4.2b)
    assert np.allclose(d.P[-1], S, rtol=1e-10, atol=1e-10)
    # the stationary P solves the algebraic Riccati equation (4.4c) (scipy's own solver)
    P_dare = scipy.linalg.solve_discrete_are(d.Phi[-1], d.Gamma[-1], Q, R)
    assert np.abs(d.P[-1] - P_dare).max() <= 1e-7 * np.abs(P_dare).max()
    ev = np.abs(np.linalg.eigvals(d.Phi[-1] + d.Gamma[-1] @ d.K[-1]))
    print(f"\nTVLQR terminal closed loop: max |eig| = {ev.max():.6f}")
    assert ev.max() < 1


def test_experiment_weights_design():
    """(6.4) on the same trajectory: finite gains, stable terminal closed loop, smaller pendulum
    gains than with (5.1) (the q8, q9 weights drop from 1e2 to 1e-5 / 1e-2)."""
    t, x_d, u_d, d = C.demo()
    de = tvlqr.design_tvlqr(t, x_d, u_d, W.TVLQR_EXPERIMENT, pset=C.pset())
    assert np.all(np.isfinite(de.K))
    assert np.abs(np.linalg.eigvals(de.Phi[-1] + de.Gamma[-1] @ de.K[-1])).max() < 1
    assert np.abs(de.K[:, :, 7]).max() < np.abs(d.K[:, :, 7]).max()
    assert np.allclose(de.K[-1], -control.dlqr(de.Phi[-1], de.Gamma[-1], W.TVLQR_EXPERIMENT.Q,
                                                 W.TVLQR_EXPERIMENT.R)[0], rtol=1e-10, atol=1e-10)


def test_zoh_methods_agree():
    t, x_d, u_d, d = C.demo()
    A, B = tvlqr.linearize_along(x_d[::400], u_d[::400], C.pset())
    P1, G1 = tvlqr.zoh(A, B, TS, method="taylor")
    P2, G2 = tvlqr.zoh(A, B, TS, method="scipy")
    assert np.abs(P1 - P2).max() < 1e-13 and np.abs(G1 - G2).max() < 1e-13


def test_constant_system_recursion_converges_to_dlqr():
    """For a time-invariant system the recursion from P_N = Q converges to dlqr's gain, and the
    stationary solution is a fixed point of (4.2c)."""
    t, x_d, u_d, d = C.demo()
    Q, R = W.TVLQR_SIMULATION.Q, W.TVLQR_SIMULATION.R
    Phi, G = d.Phi[1000], d.Gamma[1000]
    K_dlqr, S, _ = control.dlqr(Phi, G, Q, R)
    N = 8000
    K, P = tvlqr.riccati_backward(np.broadcast_to(Phi, (N, 18, 18)), np.broadcast_to(G, (N, 18, 7)), Q, R, Q)
    assert np.abs(K[0] + K_dlqr).max() <= 1e-9 * np.abs(K_dlqr).max()
    assert np.abs(P[0] - S).max() <= 1e-9 * np.abs(S).max()
    K, P = tvlqr.riccati_backward(np.broadcast_to(Phi, (50, 18, 18)), np.broadcast_to(G, (50, 18, 7)), Q, R, S)
    assert np.abs(P - S).max() <= 1e-9 * np.abs(S).max()
    assert np.abs(K + K_dlqr).max() <= 1e-9 * np.abs(K_dlqr).max()


def test_small_random_system_against_dlqr():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(4, 4))
    B = rng.normal(size=(4, 2))
    Phi, G = tvlqr.zoh(A, B, 0.05)
    Q, R = np.diag([1.0, 2.0, 3.0, 4.0]), np.diag([0.5, 2.0])
    K, P = tvlqr.riccati_backward(np.broadcast_to(Phi, (3000, 4, 4)), np.broadcast_to(G, (3000, 4, 2)), Q, R,
                                  np.zeros((4, 4)))
    K_dlqr, S, _ = control.dlqr(Phi, G, Q, R)
    assert np.allclose(K[0], -K_dlqr, rtol=1e-10, atol=1e-12) and np.allclose(P[0], S, rtol=1e-10, atol=1e-12)


def test_design_rejects_bad_trajectories():
    t, x_d, u_d, d = C.demo()
    with pytest.raises(ValueError, match="spaced"):
        tvlqr.design_tvlqr(t[:10] * 2, x_d[:10], u_d[:10], pset=C.pset())
    with pytest.raises(ValueError, match=r"\[N, 18\]|must be"):
        tvlqr.design_tvlqr(t[:10], x_d[:10, :17], u_d[:10], pset=C.pset())
    bad = x_d[:10].copy()
    bad[3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        tvlqr.design_tvlqr(t[:10], bad, u_d[:10], pset=C.pset())


def test_design_timing_n2001_recorded():
    """Timing of the N = 2001 design (printed, not asserted: DESIGN.md 9)."""
    t, x_d, u_d, d = C.demo()
    print("\nTVLQR design N=2001: " + ", ".join(f"{k} {v:.3f} s" for k, v in d.timing.items()))
    assert set(d.timing) >= {"linearize", "zoh", "dlqr", "riccati", "total"}
    assert d.table().shape == (2001, 18 + 7 + 126)
    assert np.array_equal(d.table()[5, 25:], d.K[5].ravel())


def test_tvlqr_tracks_the_trajectory_on_the_nonlinear_model():
    """Closed loop (4.8) on the RK4-integrated rigid model from a perturbed start: the error
    decays; without feedback it grows."""
    t, x_d, u_d, d = C.demo()
    P = C.pset().params
    x = ca.SX.sym("x", 18)
    row = ca.SX.sym("row", 18 + 7 + 126)
    K = ca.reshape(row[25:], 18, 7).T  # row-major 7 x 18
    u = row[18:25] + K @ (x - row[:18])
    xs, us = ca.SX.sym("xs", 18), ca.SX.sym("us", 7)
    f = ca.Function("f", [xs, us], [system.state_derivative(xs, us, ca.SX.zeros(2), P, friction=False)])
    k1 = f(x, u)
    k2 = f(x + TS / 2 * k1, u)
    k3 = f(x + TS / 2 * k2, u)
    k4 = f(x + TS * k3, u)
    step = ca.Function("step", [x, row], [x + TS / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    sim = step.mapaccum("sim", d.N - 1)
    x0 = x_d[0].copy()
    x0[:9] += np.radians([0.5, -0.5, 0.5, -0.5, 0.5, -0.5, 0.5, 1.0, 1.0])
    X = np.array(sim(x0, d.table()[:-1].T)).T
    err0 = np.abs(x0 - x_d[0])[:9].max()
    err_end = np.abs(X[-1] - x_d[-1])[:9].max()
    open_loop = d.table().copy()
    open_loop[:, 25:] = 0.0
    X_ol = np.array(sim(x0, open_loop[:-1].T)).T
    err_ol = np.abs(X_ol[-1] - x_d[-1])[:9].max()
    print(f"\nTVLQR tracking: initial {np.degrees(err0):.3f} deg, final {np.degrees(err_end):.4f} deg, "
          f"open loop final {np.degrees(err_ol):.3f} deg")
    assert err_end < 0.1 * err0
    assert err_ol > 2 * err0


# --- cascade outer loop -------------------------------------------------------------------------------


def test_selection_matrices_are_4_12_and_4_14():
    VT8 = np.zeros((4, 10))
    VT8[0, 0] = VT8[1, 2] = VT8[2, 5] = VT8[3, 8] = 1
    VT9 = np.zeros((4, 10))
    VT9[0, 1] = VT9[1, 3] = VT9[2, 4] = VT9[3, 7] = 1
    assert np.array_equal(cd.V_Q8.T, VT8) and np.array_equal(cd.V_Q9.T, VT9)


def test_upright_linearization_decouples():
    """(4.10): the (q8, rdd_y) and (q9, rdd_x) subsystems are decoupled at the upright posture."""
    A, B = cd.upright_linearization(C.pset())
    assert np.abs(cd.V_Q8.T @ A @ cd.V_Q9).max() < 1e-12 and np.abs(cd.V_Q9.T @ A @ cd.V_Q8).max() < 1e-12
    assert np.abs(cd.V_Q8.T @ B @ cd.V_RX).max() < 1e-12 and np.abs(cd.V_Q9.T @ B @ cd.V_RY).max() < 1e-12
    # rdd_z enters qdd8 only through the slight asymmetry of the pendulum (2.2.4), ~1e-7
    assert np.abs(cd.V_Q8.T @ B[:, [2]]).max() < 1e-6 and np.abs(cd.V_Q9.T @ B[:, [2]]).max() < 1e-6
    # structure of (4.10a): qdd8 depends on q8 only, qdd9 on q9 only (besides the inputs)
    assert A[2, 0] > 0 and A[3, 1] > 0 and abs(A[2, 1]) < 1e-12 and abs(A[3, 0]) < 1e-12
    assert np.array_equal(A[4:7, 7:10], np.eye(3)) and np.array_equal(B[7:10], np.eye(3))


def test_subsystem_zoh_and_integrator():
    for name, s in cd.subsystems(C.pset()).items():
        Phi, G, *_ = scipy.signal.cont2discrete((s.A, s.B, np.eye(4), np.zeros((4, 1))), TS, method="zoh")
        assert np.allclose(s.Phi, Phi, rtol=0, atol=1e-13) and np.allclose(s.Gamma, G, rtol=0, atol=1e-15)
        assert np.array_equal(s.Phi_I[4], [0, 0, TS, 0, 1]) and s.Gamma_I[4, 0] == 0
        assert np.array_equal(s.Phi_I[:4, 4], np.zeros(4))


def _eig_report(label, gains):
    ev = cd.closed_loop_eigenvalues(gains, C.pset())
    for name in ("q8", "q9"):
        print(f"  {label} {name}: k = {np.array2string(gains[name], precision=4)}, "
              f"|eig| = {np.array2string(np.sort(np.abs(ev[name])), precision=6)}")
    return ev


@pytest.mark.parametrize("variant", ["simulation", "experiment_dlqr", "experiment"])
def test_outer_loop_closed_loop_eigenvalues_inside_unit_circle(variant):
    print()
    ev = _eig_report(variant, cd.variant_gains(variant, C.pset()))
    for name in ("q8", "q9"):
        assert np.abs(ev[name]).max() < 1, (variant, name)


def test_outer_gains_against_thesis_and_dlqr_sign():
    """dlqr with (6.5): the thesis reports gains 'around 30' (q) and 'around 4' (qd) before
    hand-tuning to 25 and 2 (6.6); our k = -K_dlqr (sign of 4.16)."""
    g = cd.outer_gains(W.CASCADE_LQR_EXPERIMENT, C.pset())
    for name in ("q8", "q9"):
        assert 29 < -g[name][0] < 31 and 3.8 < -g[name][1] < 4.6
        assert 3.5 < g[name][2] < 4.5 and 3.5 < g[name][3] < 4.5  # hand-tuned: |-4|, |4.8|
        assert 0.2 < g[name][4] < 0.4  # hand-tuned: |-0.3|
        s = cd.subsystems(C.pset())[name]
        K, _, _ = control.dlqr(s.Phi_I, s.Gamma_I, W.CASCADE_LQR_EXPERIMENT[name].Q, 1.0)
        assert np.allclose(g[name], -np.ravel(K))
    g_sim = cd.outer_gains(W.CASCADE_LQR_SIMULATION, C.pset())
    print("\n  dlqr (5.4): " + ", ".join(f"{n} {np.array2string(g_sim[n], precision=4)}" for n in g_sim))
    print("  dlqr (6.5): " + ", ".join(f"{n} {np.array2string(g[n], precision=4)}" for n in g))
    print(f"  hand-tuned (6.6) as printed {W.CASCADE_GAINS_HAND_TUNED_PRINTED}, used {W.CASCADE_GAINS_HAND_TUNED}")


def test_hand_tuned_gains_as_printed_are_unstable_in_either_sign():
    """Documents the sign issue of (6.6) (see weights.CASCADE_GAINS_HAND_TUNED)."""
    k = W.CASCADE_GAINS_HAND_TUNED_PRINTED
    for sign in (+1, -1):
        ev = cd.closed_loop_eigenvalues({"q8": sign * k, "q9": sign * k}, C.pset())
        assert max(np.abs(ev["q8"]).max(), np.abs(ev["q9"]).max()) > 1.0005
    # the corrected vector differs from -printed only in the rd entry
    assert np.array_equal(W.CASCADE_GAINS_HAND_TUNED * [-1, -1, -1, 1, -1], W.CASCADE_GAINS_HAND_TUNED_PRINTED)
