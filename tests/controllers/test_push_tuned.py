"""The push-tuned score variant (docs/push-tuning.md) and the weight checks of its design.

The variant's k_q8, k_q9 in cosim/score/variants.toml are recomputed here independently of
pyfmu_controllers.cascade_design's own discretization: the outer subsystems (4.11)/(4.13) are
cut from the upright linearization (4.9)-(4.10) by the rows of (4.12)/(4.14) written out here,
discretized by scipy's ZOH, extended by the integrator (4.15c-d) and handed to python-control's
``dlqr`` (the function cascade_design.outer_gains uses) with the Q8, Q9, R the variant's
description states; the gains of (4.16) are -K, the closed-loop poles the eigenvalues of
Phi_I + Gamma_I k^T computed here."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.signal

from cosim.score import shipped_variants
from cosim.score.protocol import VARIANTS_FILE
from pyfmu_controllers import cascade_design as cd
from pyfmu_controllers import weights as W

from . import common as C

# the variant's description: Q8 for the (q8, rdd_y) subsystem, Q9 for (q9, rdd_x), R = 1 for both
Q_PUSH = {"q8": np.diag([1.0, 300.0, 150.0, 100.0, 50.0]), "q9": np.diag([1.0, 150.0, 150.0, 10.0, 50.0])}
R_PUSH = np.array([[1.0]])
Q4_PUSH = 1.46  # the description's q_r0[4] [rad]
ROWS = {"q8": ([0, 2, 5, 8], 1), "q9": ([1, 3, 4, 7], 0)}  # (4.12), (4.14): state rows, rdd column


def _independent_loops(Q, R) -> dict[str, tuple]:
    """Per subsystem (Phi_I, Gamma_I) of (4.15) built here; Q one matrix or {q8: .., q9: ..}."""
    A_p, B_p = cd.upright_linearization(C.pset())
    out = {}
    for name, (rows, col) in ROWS.items():
        A = A_p[np.ix_(rows, rows)]
        B = B_p[np.ix_(rows, [col])]
        Phi, G, *_ = scipy.signal.cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), W.TS, method="zoh")
        PhiI = np.block([[Phi, np.zeros((4, 1))], [np.array([[0.0, 0.0, W.TS, 0.0, 1.0]])]])
        GI = np.vstack([G, [[0.0]]])
        out[name] = (PhiI, GI)
    return out


def _independent_gains(Q, R) -> dict[str, np.ndarray]:
    out = {}
    for name, (PhiI, GI) in _independent_loops(Q, R).items():
        K, _, _ = control.dlqr(PhiI, GI, Q[name] if isinstance(Q, dict) else Q, R)
        out[name] = -np.ravel(K)
    return out


def test_push_tuned_gains_are_dlqr_of_the_stated_weights():
    v = {x.name: x for x in shipped_variants()}["push-tuned"]
    # the description states the weights the gains come from, and the r0 retreat
    assert "Q8 = diag(1, 300, 150, 100, 50) for the (q8, rdd_y) subsystem" in v.description
    assert "Q9 = diag(1, 150, 150, 10, 50) for the (q9, rdd_x) subsystem, R = 1" in v.description
    assert "q_r0[4] = 1.46 rad" in v.description
    ref = _independent_gains(Q_PUSH, R_PUSH)
    for name in ("q8", "q9"):
        k = np.array(v.parameters[f"cascade.k_{name}[1..5]"], float)
        assert np.allclose(k, ref[name], rtol=1e-9, atol=0.0), (name, k, ref[name])
    # on top of sr-inverse, only r0's elbow angle changed (within Table A.1's |q4| <= 120 deg)
    sr = {x.name: x for x in shipped_variants()}["sr-inverse"].parameters
    assert v.parameters["cascade.q_r0[4]"] == Q4_PUSH and sr["cascade.q_r0[4]"] == 1.35
    assert abs(Q4_PUSH) < np.deg2rad(120.0)
    rest = {k: x for k, x in v.parameters.items() if not k.startswith("cascade.k_q") and k != "cascade.q_r0[4]"}
    assert rest == {k: x for k, x in sr.items() if k != "cascade.q_r0[4]"}
    # the closed outer loops (built here) are stable (|z| < 1); the fastest pole |ln z| / Ts is
    # 90.7 rad/s (q8) and 68.1 rad/s (q9), against 10.6 rad/s for (5.4) and the inner loop's
    # 22 rad/s of (5.5); cascade_design's own eigenvalues agree
    loops = _independent_loops(Q_PUSH, R_PUSH)
    own = cd.closed_loop_eigenvalues({n: np.array(v.parameters[f"cascade.k_{n}[1..5]"]) for n in ("q8", "q9")},
                                     C.pset())
    fastest = {}
    for n, (PhiI, GI) in loops.items():
        ev = np.linalg.eigvals(PhiI + GI @ np.array(v.parameters[f"cascade.k_{n}[1..5]"])[None, :])
        assert np.abs(ev).max() < 1.0
        assert np.allclose(np.sort_complex(ev), np.sort_complex(own[n].astype(complex)), rtol=1e-9, atol=1e-12)
        fastest[n] = max(abs(np.log(ev.astype(complex)))) / W.TS
    assert fastest["q8"] == pytest.approx(90.7, abs=0.1) and fastest["q9"] == pytest.approx(68.1, abs=0.1)


def test_scan_thesis_row_is_the_thesis_design():
    """The scan's candidate (1, 1, 15, 1, 5; R = 1) is (5.4): its gains are the independent
    dlqr of (5.4)'s weights, and the push-tuned gains printed by --print-gains are the file's."""
    from benchmarks.push_lqr_scan import design, gains_toml

    g, fastest, _ = design((1.0, 1.0, 15.0, 1.0, 5.0, 1.0))
    ref = _independent_gains(W.CASCADE_LQR_SIMULATION["q8"].Q, W.CASCADE_LQR_SIMULATION["q8"].R)
    for name in ("q8", "q9"):
        assert np.allclose(g[name], ref[name], rtol=1e-9, atol=0.0)
    assert g["q8"][0] == pytest.approx(-31.822, abs=1e-3)  # the cascade FMU's default k_q8[1]
    assert fastest == pytest.approx(10.58, abs=0.01)
    line = gains_toml((1.0, 300.0, 150.0, 100.0, 50.0, 1.0, 1.0, 150.0, 150.0, 10.0, 50.0, 1.0), q4=1.46)
    assert line in VARIANTS_FILE.read_text()


def test_scan_separate_weights_and_candidate_parsing():
    """A 12-number candidate designs q8 from the first six weights and q9 from the last six (the
    independent dlqr of each); 6 numbers give both the same; a malformed candidate is refused
    with a message naming the expected form."""
    from benchmarks.push_lqr_scan import design, parse_candidate, table

    c = parse_candidate("1,300,150,100,50,1/1,150,150,10,50,1")
    assert c == (1.0, 300.0, 150.0, 100.0, 50.0, 1.0, 1.0, 150.0, 150.0, 10.0, 50.0, 1.0)
    g, fastest, _ = design(c)
    ref = _independent_gains(Q_PUSH, R_PUSH)
    for name in ("q8", "q9"):
        assert np.allclose(g[name], ref[name], rtol=1e-9, atol=0.0)
    assert fastest == pytest.approx(90.68, abs=0.01)
    assert parse_candidate("1,150,150,10,50,1") == (1.0, 150.0, 150.0, 10.0, 50.0, 1.0)
    g6, _, _ = design(parse_candidate("1,150,150,10,50,1"))
    assert np.allclose(g6["q9"], ref["q9"], rtol=1e-9, atol=0.0) and not np.allclose(g6["q8"], ref["q8"])
    for bad in ("1,150,150,10,50", "1,2,3,4,5,6/1,2,3", "1,a,3,4,5,6", "1,2,3,4,5,6/1,2,3,4,5,6/1,2,3,4,5,6"):
        with pytest.raises(SystemExit, match="expected"):
            parse_candidate(bad)
    # the table shows q8/q9 where they differ, and the r0 retreat when a record has one
    rec = {"candidate": list(c), "fastest_pole_rad_s": fastest, "inner": None, "q_r0[4]": 1.46,
           "axes": {"push_px": {"levels": [0.014, 0.016], "success": [True, False],
                                "why": ["ok", "limit axis 4 velocity x1.16"], "largest_level_passed": 0.014}}}
    assert table([rec]).splitlines()[2] == ("| 1 | 300/150 | 150 | 100/10 | 50 | 1 | 90.7 | 1.46 | 0.014 | "
                                           "px 0.016: limit axis 4 velocity x1.16 |")


@pytest.mark.parametrize("args, matrix, what", [
    ((-1.0, 1.0, 15.0, 1.0, 5.0, 1.0), "Q", "not positive semi-definite (smallest eigenvalue -1)"),
    ((1.0, 1.0, 15.0, 1.0, 5.0, 0.0), "R", "not positive definite (smallest eigenvalue 0)"),
    ((1.0, 1.0, 15.0, 1.0, 5.0, -0.5), "R", "not positive definite (smallest eigenvalue -0.5)"),
    ((1.0, float("nan"), 15.0, 1.0, 5.0, 1.0), "Q", "not finite"),
])
def test_check_weights_refuses_non_psd_q_and_non_pd_r(args, matrix, what):
    with pytest.raises(ValueError) as e:
        cd.diagonal_weights(*args, source="test")
    msg = str(e.value)
    assert msg.startswith(f"cascade LQR weights['q8'].{matrix}: {what}"), msg
    assert ("expected Q >= 0" in msg) if what.startswith("not positive semi") else True
    assert ("expected R > 0" in msg) if what.startswith("not positive definite") else True


def test_check_weights_refuses_asymmetric_wrong_shape_and_missing():
    Q = np.diag([1.0, 1.0, 15.0, 1.0, 5.0])
    Qa = Q.copy()
    Qa[0, 1] = 0.5  # asymmetric (its eigenvalues would be those of a PSD matrix)
    R = np.array([[1.0]])
    cases = [({"q8": W.LQRWeights(Qa, R, "t"), "q9": W.LQRWeights(Q, R, "t")}, r"\['q8'\]\.Q: not symmetric"),
             ({"q8": W.LQRWeights(Q, R, "t"), "q9": W.LQRWeights(Q[:4, :4], R, "t")},
              r"\['q9'\]\.Q: shape \(4, 4\), expected \(5, 5\)"),
             ({"q8": W.LQRWeights(Q, R, "t")}, r"subsystem 'q9' missing")]
    for w, pat in cases:
        with pytest.raises(ValueError, match=pat):
            cd.outer_gains(w, C.pset())
    # a PSD Q with a zero eigenvalue is accepted (as (4.16) allows), and gives dlqr's gains
    Q0 = np.diag([1.0, 0.0, 15.0, 1.0, 5.0])
    g = cd.outer_gains({n: W.LQRWeights(Q0, R, "t") for n in ("q8", "q9")}, C.pset())
    assert np.allclose(g["q9"], _independent_gains(Q0, R)["q9"], rtol=1e-9, atol=0.0)

