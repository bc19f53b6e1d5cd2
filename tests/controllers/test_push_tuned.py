"""The push-tuned score variant (docs/push-tuning.md) and the weight checks of its design.

The variant's k_q8, k_q9 in cosim/score/variants.toml are recomputed here independently of
pyfmu_controllers.cascade_design's own discretization: the outer subsystems (4.11)/(4.13) are
cut from the upright linearization (4.9)-(4.10) by the rows of (4.12)/(4.14) written out here,
discretized by scipy's ZOH, extended by the integrator (4.15c-d) and handed to python-control's
``dlqr`` (the function cascade_design.outer_gains uses) with the Q, R the variant's
description states; the gains of (4.16) are -K."""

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

Q_PUSH = np.diag([1.0, 150.0, 150.0, 10.0, 50.0])  # the variant's description
R_PUSH = np.array([[1.0]])
ROWS = {"q8": ([0, 2, 5, 8], 1), "q9": ([1, 3, 4, 7], 0)}  # (4.12), (4.14): state rows, rdd column


def _independent_gains(Q, R) -> dict[str, np.ndarray]:
    A_p, B_p = cd.upright_linearization(C.pset())
    out = {}
    for name, (rows, col) in ROWS.items():
        A = A_p[np.ix_(rows, rows)]
        B = B_p[np.ix_(rows, [col])]
        Phi, G, *_ = scipy.signal.cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), W.TS, method="zoh")
        PhiI = np.block([[Phi, np.zeros((4, 1))], [np.array([[0.0, 0.0, W.TS, 0.0, 1.0]])]])
        GI = np.vstack([G, [[0.0]]])
        K, _, _ = control.dlqr(PhiI, GI, Q, R)
        out[name] = -np.ravel(K)
    return out


def test_push_tuned_gains_are_dlqr_of_the_stated_weights():
    v = {x.name: x for x in shipped_variants()}["push-tuned"]
    # the description states the weights the gains come from
    assert "Q = diag(1, 150, 150, 10, 50), R = 1" in v.description
    ref = _independent_gains(Q_PUSH, R_PUSH)
    for name in ("q8", "q9"):
        k = np.array(v.parameters[f"cascade.k_{name}[1..5]"], float)
        assert np.allclose(k, ref[name], rtol=1e-9, atol=0.0), (name, k, ref[name])
    # on top of sr-inverse, nothing else changed
    sr = {x.name: x for x in shipped_variants()}["sr-inverse"].parameters
    assert {k: x for k, x in v.parameters.items() if not k.startswith("cascade.k_q")} == sr
    # the closed outer loops are stable (|z| < 1); the fastest pole |ln z| / Ts is 68.1 rad/s
    # (q9; q8: 64.2), against 10.6 rad/s for (5.4) and the inner loop's 22 rad/s of (5.5)
    ev = cd.closed_loop_eigenvalues({n: np.array(v.parameters[f"cascade.k_{n}[1..5]"]) for n in ("q8", "q9")},
                                    C.pset())
    fastest = {n: max(abs(np.log(ev[n].astype(complex)))) / W.TS for n in ("q8", "q9")}
    assert all(np.abs(ev[n]).max() < 1.0 for n in ("q8", "q9"))
    assert fastest["q9"] == pytest.approx(68.1, abs=0.1) and fastest["q8"] == pytest.approx(64.2, abs=0.1)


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
    line = gains_toml((1.0, 150.0, 150.0, 10.0, 50.0, 1.0))
    assert line in VARIANTS_FILE.read_text()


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

