"""Analytic partial derivatives of the forward dynamics (2.43), for cheap exact Jacobians.

CasADi's automatic differentiation of ``qdd = D(q)^-1 (tau - C qd - g + J_e^T F)`` goes through
every Denavit-Hartenberg product of the world-frame kinematics and costs about 25 derivative
evaluations for the 18 x 27 Jacobian of the rigid plant. Two facts make it much cheaper
(the same ones Pinocchio's ``computeABADerivatives`` is built on, Carpentier and Mansard,
"Analytical derivatives of rigid body dynamics algorithms", RSS 2018):

1. Differentiating ``ID(q, qd, qdd, F) = D qdd + C qd + g - J_e^T F`` (RNEA) at the solution
   ``qdd = FD(q, qd, tau, F)`` of ``ID = tau`` gives

       d qdd / d z = D^-1 (d tau / d z - d ID / d z |qdd fixed),   z in (q, qd, tau, F),

   so only the inverse dynamics is differentiated, never the mass matrix or its factorization
   (D^-1 is applied by the LDL^T factors the forward dynamics already uses).
2. Joint i turns every body k >= i rigidly about its world axis (z_i, p_i), so the world-frame
   kinematic quantities move by cross products: a direction v of such a body by z_i x v, a
   point r by z_i x (r - p_i), a rotation R by [z_i]x R. ``d ID / d q_i`` is then one
   forward-mode derivative of the RNEA with respect to its kinematic inputs along these
   analytic tangents, instead of a derivative through the trigonometry of the chain.

Result for the rigid plant: 29 k operations instead of 90 k for CasADi's automatic Jacobian,
exact to 2e-13 relative; the FMU's whole Jacobian requested seed by seed costs about 19 one
fmi2GetDerivatives (1.8 Pinocchio computeABADerivatives) instead of about 145 before
(``cosim bench plants``). Pinocchio's closed-form recursions (the paper's Algorithm 1) would be
the next step towards the 6x goal of issue 12.
"""

from __future__ import annotations

import casadi as ca

from . import dynamics as dyn
from . import system
from .parameters import Params

N_Q = system.N_Q


def _ldl_solve(L: list, Dg: list, B: ca.SX) -> ca.SX:
    """Solve L diag(Dg) L^T X = B for a matrix B, column by column (one division per pivot)."""
    n = len(Dg)
    inv = [1 / d for d in Dg]
    cols = []
    for c in range(B.shape[1]):
        y = [None] * n
        for i in range(n):
            y[i] = B[i, c] - sum((L[i][m] * y[m] for m in range(i)), ca.SX(0))
        x = [None] * n
        for i in reversed(range(n)):
            x[i] = y[i] * inv[i] - sum((L[m][i] * x[m] for m in range(i + 1, n)), ca.SX(0))
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)


class _WorldJoint(dyn.Joint):
    """A joint whose body is given by its world-frame centre of mass and inertia."""

    def __init__(self, kind, axis, point, c, I_world, m):
        super().__init__(kind, axis, point, None, None, m)
        self._c, self._I = c, I_world

    def com_world(self) -> ca.SX:
        return self._c

    def inertia_world(self) -> ca.SX:
        return self._I


def _sym_inertia(name: str) -> tuple[ca.SX, ca.SX]:
    """A symmetric 3x3 symbol matrix and its 6 free entries (xx yy zz xy xz yz)."""
    e = ca.SX.sym(name, 6)
    M = ca.vertcat(ca.horzcat(e[0], e[3], e[4]), ca.horzcat(e[3], e[1], e[5]), ca.horzcat(e[4], e[5], e[2]))
    return M, e


def _sym6(M) -> ca.SX:
    return ca.vertcat(M[0, 0], M[1, 1], M[2, 2], M[0, 1], M[0, 2], M[1, 2])


def _cross_matrix(w) -> ca.SX:
    return ca.vertcat(ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]), ca.horzcat(-w[1], w[0], 0))


def _symbolic_joints(joints: list[dyn.Joint]) -> tuple[list[dyn.Joint], ca.SX, ca.SX, list]:
    """Copies of the joints whose axis, point, world centre of mass and world inertia are fresh
    symbols; returns the copies, the stacked symbols, the stacked actual expressions (same
    order) and the actual (axis, point, c, I_world) per joint."""
    out, syms, vals, actual = [], [], [], []
    for k, j in enumerate(joints):
        a, pt, c = ca.SX.sym(f"a{k}", 3), ca.SX.sym(f"p{k}", 3), ca.SX.sym(f"c{k}", 3)
        I, e = _sym_inertia(f"I{k}")
        out.append(_WorldJoint(j.kind, a, pt, c, I, j.m))
        syms += [a, pt, c, e]
        cw, Iw = j.com_world(), j.inertia_world()
        vals += [j.axis, j.point, cw, _sym6(Iw)]
        actual.append((j.axis, j.point, cw, Iw))
    return out, ca.vertcat(*syms), ca.vertcat(*vals), actual


def _tangents(actual: list, pe) -> ca.SX:
    """d(kinematic inputs, rod end) / d q_i for i = 0..8, one column each (fact 2 above):
    a vector v turns into z_i x v, a point r into z_i x (r - p_i), an inertia I into
    [z_i]x I - I [z_i]x."""
    cols = []
    for i in range(len(actual)):
        zi, pi = actual[i][0], actual[i][1]
        Z = _cross_matrix(zi)
        rows = []
        for k, (a, pt, c, Iw) in enumerate(actual):
            moves_joint = k > i        # joint k sits on body k-1
            moves_body = k >= i
            rows += [ca.cross(zi, a) if moves_joint else ca.SX.zeros(3),
                     ca.cross(zi, pt - pi) if moves_joint else ca.SX.zeros(3),
                     ca.cross(zi, c - pi) if moves_body else ca.SX.zeros(3),
                     _sym6(Z @ Iw - Iw @ Z) if moves_body else ca.SX.zeros(6)]
        rows.append(ca.cross(zi, pe - pi))
        cols.append(ca.vertcat(*rows))
    return ca.horzcat(*cols)


def forward_dynamics_derivatives(q: ca.SX, qd: ca.SX, tau9, F_ext, P: Params,
                                 friction: bool = True, rotor_inertia=None) -> tuple[ca.SX, ...]:
    """``qdd`` of (2.43) for the generalized torque ``tau9`` (9 entries, the input map (2.40)
    already applied) and its partial derivatives ``(qdd, d/dq, d/dqd, d/dtau9, d/dF_ext)``:
    9x9, 9x9, 9x9 (= D^-1) and 9x2. Friction (a function of qd) is included.

    ``rotor_inertia``: optional constant diagonal (7 entries, joints 1..7) added to the mass
    matrix, as in the quasi-static model (4.28) (:mod:`.singular_perturbation`); being
    constant, it changes only the matrix that is inverted, not d ID / d(q, qd)."""
    js = system.joints(q, P)
    M = dyn.composite_mass_matrix(js)
    if rotor_inertia is not None:
        M = M + ca.diag(ca.vertcat(*rotor_inertia, 0, 0))
    L, Dg = dyn.ldl_factors(M)
    pe = system.rod_end_position(q, P)
    F = ca.SX.sym("F", 2)
    rhs = ca.vertcat(*[tau9[i] for i in range(N_Q)]) - dyn.rnea(js, qd, ca.SX.zeros(N_Q), P.g, (system.external_force(F_ext), pe))
    dfric = ca.SX.zeros(N_Q, N_Q)
    if friction:
        fr = system.friction_torque(qd, P)
        rhs = rhs + fr
        dfric = ca.jacobian(fr, qd)
    qdd = _ldl_solve(L, Dg, rhs)

    # the inverse dynamics on symbolic kinematics, differentiated, then evaluated at the state
    sj, ksym, kval, actual = _symbolic_joints(js)
    pe_s, qd_s, qdd_s = ca.SX.sym("pe", 3), ca.SX.sym("qd", N_Q), ca.SX.sym("qdd", N_Q)
    ID = dyn.rnea(sj, qd_s, qdd_s, P.g, (system.external_force(F), pe_s))
    kin_s = ca.vertcat(ksym, pe_s)
    kin = ca.vertcat(kval, pe)
    tangents = _tangents(actual, pe)
    T = ca.SX.sym("T", tangents.sparsity())  # structural zeros: joint i moves bodies >= i only
    seeds = ca.diagcat(T, ca.SX.eye(N_Q))
    dID = ca.jtimes(ID, ca.vertcat(kin_s, qd_s), seeds)
    dq, dqd, dF = ca.substitute(
        [dID[:, :N_Q], dID[:, N_Q:], ca.jacobian(ID, F)],
        [kin_s, T, qd_s, qdd_s, F],
        [ca.densify(kin), tangents, qd, qdd, ca.vertcat(F_ext[0], F_ext[1])])
    rhs_d = ca.horzcat(-dq, dfric - dqd, ca.SX.eye(N_Q), -dF)
    sol = _ldl_solve(L, Dg, rhs_d)
    return qdd, sol[:, :N_Q], sol[:, N_Q:2 * N_Q], sol[:, 2 * N_Q:3 * N_Q], sol[:, 3 * N_Q:]


def acceleration_jacobian(q: ca.SX, qd: ca.SX, tau9, F_ext, P: Params, z: ca.SX,
                          friction: bool = True, rotor_inertia=None) -> ca.SX:
    """d qdd / d z (9 x len(z)) of (2.43) for any z the arguments depend on (for example the
    plant's [x; u]): the chain rule over the partials of :func:`forward_dynamics_derivatives`,
    where ``d tau9 / d z`` and the selections ``d q / d z`` ... are cheap CasADi Jacobians."""
    _, Aq, Aqd, Minv, AF = forward_dynamics_derivatives(q, qd, tau9, F_ext, P, friction, rotor_inertia)
    tau9 = ca.vertcat(*[tau9[i] for i in range(N_Q)])
    F = ca.vertcat(F_ext[0], F_ext[1])
    return (Aq @ ca.jacobian(q, z) + Aqd @ ca.jacobian(qd, z) + Minv @ ca.jacobian(tau9, z)
            + AF @ ca.jacobian(F, z))


def state_jacobian(xdot: ca.SX, y: ca.SX, z: ca.SX, qdd_rows: slice, J_qdd: ca.SX) -> ca.SX:
    """d(xdot; y) / d z with the rows ``qdd_rows`` of xdot (the joint accelerations) taken from
    ``J_qdd`` and every other row from CasADi's automatic Jacobian (they are cheap)."""
    rows = []
    n = xdot.numel()
    start, stop = qdd_rows.start, qdd_rows.stop
    if start:
        rows.append(ca.jacobian(xdot[:start], z))
    rows.append(J_qdd)
    if stop < n:
        rows.append(ca.jacobian(xdot[stop:], z))
    if y.numel():
        rows.append(ca.jacobian(y, z))
    return ca.vertcat(*rows)
