"""The BLT sorting of sip_plants.blt on small hand-written systems, with known solutions."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from sip_plants.blt import ModelicaError, solve_blt


def syms(names: str) -> list[ca.SX]:
    return [ca.SX.sym(n) for n in names.split()]


def evaluate(sol, known: ca.SX, value) -> np.ndarray:
    return np.array(ca.Function("f", [known], [ca.vertcat(*sol.values)])(value)).ravel()


def test_a_chain_is_solved_one_equation_at_a_time_in_dependency_order():
    a, b, c, d = syms("a b c d")
    p = ca.SX.sym("p")
    # listed backwards: d needs c needs b needs a; the coefficient of c (2 + a^2) depends on a
    eqs = [d - c * b - p, (2 + a**2) * c - b, b - 3 * a - p, 2 * a - p]
    sol = solve_blt(eqs, ca.vertcat(a, b, c, d), p, [2.0])
    assert [blk.unknowns for blk in sol.blocks] == [[0], [1], [2], [3]]
    assert [blk.equations for blk in sol.blocks] == [[3], [2], [1], [0]]
    assert all(not blk.tears for blk in sol.blocks)
    pv = 0.7
    av = pv / 2
    bv = 3 * av + pv
    cv = bv / (2 + av**2)
    assert evaluate(sol, p, pv) == pytest.approx([av, bv, cv, cv * bv + pv], rel=1e-15)
    # only the solved unknowns are substituted: no unknown symbol is left
    assert not ca.depends_on(ca.vertcat(*sol.values), ca.vertcat(a, b, c, d))


def test_an_algebraic_loop_is_one_linear_block_torn_and_solved():
    x1, x2, x3, w = syms("x1 x2 x3 w")
    p, q = ca.SX.sym("p"), ca.SX.sym("q")
    # x1..x3 form a loop (a cyclic linear system, coefficients depending on the known q);
    # w follows from the loop
    eqs = [w - x1 * x3,
           x1 + q * x2 - p,
           x2 - 2 * x3 - 1,
           (1 + q**2) * x3 + x1 - 4]
    sol = solve_blt(eqs, ca.vertcat(x1, x2, x3, w), ca.vertcat(p, q), [1.0, 0.5], prefer_tear={2})
    sizes = [len(blk.unknowns) for blk in sol.blocks]
    assert sizes == [3, 1]
    loop = sol.blocks[0]
    assert sorted(loop.unknowns) == [0, 1, 2] and loop.tears == [2]  # the preferred tear
    for pv, qv in [(1.0, 0.5), (-2.0, 3.0)]:
        A = np.array([[1, qv, 0], [0, 1, -2], [1, 0, 1 + qv**2]])
        xs = np.linalg.solve(A, [pv, 1, 4])
        got = evaluate(sol, ca.vertcat(p, q), [pv, qv])
        assert got == pytest.approx(np.r_[xs, xs[0] * xs[2]], rel=1e-13)
        # implicit-function Jacobian of the tears (x3) and of an unknown without a torn block
        # against the derivative of the numpy solution: dx/dp = A^-1 e1, dx/dq = -A^-1 dA/dq x
        dA_dq = np.array([[0, 1, 0], [0, 0, 0], [0, 0, 2 * qv]])
        dx = np.c_[np.linalg.solve(A, [1, 0, 0]), -np.linalg.solve(A, dA_dq @ xs)]
        jac = sol.jacobian([2], ca.vertcat(p, q))
        assert np.array(ca.Function("j", [p, q], [jac])(pv, qv)) == pytest.approx(dx[2:3], rel=1e-13)
    assert sol.jacobian([3], ca.vertcat(p, q)) is None  # w needs the block other than as a tear


def test_a_nonlinear_block_is_refused_with_its_equations_and_unknowns():
    a, b, c = syms("a b c")
    p = ca.SX.sym("p")
    eqs = [c - a - b, a * b - p, a + b - 3]
    with pytest.raises(ModelicaError) as e:
        solve_blt(eqs, ca.vertcat(a, b, c), p, [2.0])
    msg = str(e.value)
    assert "a block of 2 equations is nonlinear in its own unknowns" in msg
    assert "Unknowns: ['a', 'b']" in msg
    assert "((a*b)-p) = 0" in msg and "((a+b)-3) = 0" in msg
    assert "c" not in msg.split("Unknowns:")[1].split(";")[0]  # c is not part of the block


def test_a_scalar_equation_nonlinear_in_its_unknown_is_refused():
    a = ca.SX.sym("a")
    p = ca.SX.sym("p")
    with pytest.raises(ModelicaError, match="a scalar block is nonlinear in its own unknowns.*Unknowns: \\[.a.\\]"):
        solve_blt([ca.sin(a) - p], a, p, [0.1])


def test_a_zero_coefficient_is_refused():
    a, b = syms("a b")
    p = ca.SX.sym("p")
    # cos(pi/2) = 6e-17: structurally present, zero in exact arithmetic
    with pytest.raises(ModelicaError, match="would define a, but its coefficient is zero at the default "
                       "parameters and the test state"):
        solve_blt([np.cos(np.pi / 2) * a - p, b - a], ca.vertcat(a, b), p, [1.0])
    # a coefficient that depends on the known p, zero at the test point p = 1
    with pytest.raises(ModelicaError, match="coefficient is zero"):
        solve_blt([(p - 1) * a - 2, b - a], ca.vertcat(a, b), p, [1.0])


def test_a_singular_linear_block_is_refused():
    a, b = syms("a b")
    p = ca.SX.sym("p")
    with pytest.raises(ModelicaError, match="singular at the default parameters"):
        solve_blt([a + b - p, 2 * a + 2 * b - 1], ca.vertcat(a, b), p, [1.0])


def test_structurally_singular_and_unbalanced_systems_are_refused():
    a, b = syms("a b")
    p = ca.SX.sym("p")
    with pytest.raises(ModelicaError, match="structurally singular.*unknowns no equation determines: \\['b'\\]"):
        solve_blt([a - p, 2 * a - 1], ca.vertcat(a, b), p, [1.0])
    with pytest.raises(ModelicaError, match="1 equations for 2 unknowns"):
        solve_blt([a - p], ca.vertcat(a, b), p, [1.0])


def test_a_long_chain_grows_linearly():
    """Each equation gets only the unknowns it holds substituted, into a shared graph: the
    solution of a chain of n equations is evaluated in O(n) operations (the old elimination
    substituted into every remaining equation: quadratic)."""
    p = ca.SX.sym("p")
    counts = {}
    for n in (200, 400):
        v = [ca.SX.sym(f"v{k}") for k in range(n)]
        eqs = [v[0] - p] + [v[k] - (0.5 * v[k - 1] + ca.sin(v[k - 1])) for k in range(1, n)]
        sol = solve_blt(eqs[::-1], ca.vertcat(*v), p, [0.3])
        f = ca.Function("f", [p], [ca.vertcat(*sol.values)])
        counts[n] = f.n_instructions()
        x = 0.3
        for _ in range(1, n):
            x = 0.5 * x + np.sin(x)
        assert float(f(0.3)[-1]) == pytest.approx(x, rel=1e-14)
    assert counts[400] <= 2.05 * counts[200]


def test_a_modelica_model_with_a_nonlinear_loop_is_refused_naming_its_variables(tmp_path):
    """End to end through pymoca: the message names the Modelica variables and parameters."""
    from sip_plants import from_modelica as fm

    pkg = tmp_path / "Loop"
    pkg.mkdir()
    (pkg / "package.mo").write_text("package Loop\nend Loop;\n")
    (pkg / "package.order").write_text("Nonlinear\n")
    (pkg / "Nonlinear.mo").write_text(
        "within Loop;\nmodel Nonlinear\n  parameter Real c = 2;\n  Real s(start = 0);\n  Real a;\n  Real b;\n"
        "equation\n  der(s) = a + b;\n  a*b = c;\n  a + b = 3;\nend Nonlinear;\n")
    dae = fm.to_sx(fm.translate("Loop.Nonlinear", tmp_path), "Nonlinear")
    with pytest.raises(ModelicaError) as e:
        fm.solve_dae(dae)
    msg = str(e.value)
    assert "a block of 2 equations is nonlinear in its own unknowns" in msg
    assert "Unknowns: ['a', 'b']" in msg and "((a*b)-c) = 0" in msg and "((a+b)-3) = 0" in msg
