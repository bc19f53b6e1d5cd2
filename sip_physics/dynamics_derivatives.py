"""Analytic partial derivatives of the forward dynamics (2.43), for cheap exact Jacobians.

CasADi's automatic differentiation of ``qdd = D(q)^-1 (tau - C qd - g + J_e^T F)`` goes through
every Denavit-Hartenberg product of the world-frame kinematics (90 k operations for the 18 x 27
Jacobian of the rigid plant, about 145 derivative evaluations). Here instead (the approach of
Pinocchio's ``computeABADerivatives``, Carpentier and Mansard, "Analytical derivatives of rigid
body dynamics algorithms", RSS 2018):

1. Differentiating ``ID(q, qd, qdd, F) = D qdd + C qd + g - J_e^T F`` (RNEA) at the solution
   ``qdd = FD(q, qd, tau, F)`` of ``ID = tau`` gives

       d qdd / d z = D^-1 (d tau / d z - d ID / d z |qdd fixed),   z in (q, qd, tau, F),

   so only the inverse dynamics is differentiated, never the mass matrix or its factorization;
   D^-1 is formed once from the LDL^T factors (:func:`_ldl_inverse`).
2. ``d ID / d q`` and ``d ID / d qd`` in closed form (:func:`rnea_derivatives`): one
   world-frame spatial pass (velocities, accelerations, composite inertias, their rates,
   momenta and forces) and one dot product per entry, using that joint j turns the bodies
   k >= j rigidly and a rigid motion of everything leaves ID invariant. The same pass gives the
   bias forces for qdd, and the composite inertia is shared with the mass matrix (2.35).

Result for the rigid plant: 13.4 k operations (the Jacobian d(xdot; y)/d(x; u) with the tool
position rows), exact to 1e-13 against CasADi's automatic Jacobian and to 1e-9 against
Pinocchio's computeABADerivatives on its independent model (tests/model/test_dynamics_
derivatives.py). The FMU's whole Jacobian requested seed by seed costs about 5 evaluations
of fmi2GetDerivatives (0.6 of Pinocchio's computeABADerivatives in C++, a fifth of forward
differences; ``cosim bench plants``, key ``jacobian``). Its generated code (about 165 kB of
machine code) runs at half the operations per ns of the derivatives; compiled for FMA CPUs
(fmu_build/codegen.py, ``CPU_CLONES_HEADER``) it is about 1.4x faster.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from . import dynamics as dyn
from . import kinematics as kin
from . import system
from .parameters import Params

N_Q = system.N_Q


def _ldl_inverse(L: list, Dg: list) -> ca.SX:
    """(L diag(Dg) L^T)^-1 = L^-T diag(Dg)^-1 L^-1, each entry of the upper half computed once
    (about 600 operations for 9 x 9, a third less than solving for the identity's columns)."""
    n = len(Dg)
    X = [[None] * n for _ in range(n)]  # X = L^-1, unit lower triangular
    for k in range(n):
        X[k][k] = ca.SX(1)
        for i in range(k + 1, n):
            X[i][k] = -sum((L[i][m] * X[m][k] for m in range(k, i)), ca.SX(0))
    inv = [1 / d for d in Dg]
    M = ca.SX(n, n)
    for b in range(n):
        Y = [X[k][b] * inv[k] for k in range(b, n)]
        for a in range(b + 1):
            M[a, b] = sum((X[k][a] * Y[k - b] for k in range(b, n)), ca.SX(0))
            M[b, a] = M[a, b]
    return M


class _SymmetricJoint(dyn.Joint):
    """A joint whose world inertia R I R^T is formed entry by entry on the upper triangle and
    mirrored (the same numbers as :meth:`dynamics.Joint.inertia_world` up to rounding, a sixth
    fewer operations)."""

    def inertia_world(self) -> ca.SX:
        R = self.R
        RI = R @ ca.SX(ca.vertcat(*[ca.horzcat(*row) for row in self.inertia]))
        W = [[None] * 3 for _ in range(3)]
        for a in range(3):
            for b in range(a, 3):
                W[a][b] = W[b][a] = RI[a, 0] * R[b, 0] + RI[a, 1] * R[b, 1] + RI[a, 2] * R[b, 2]
        return ca.vertcat(*[ca.horzcat(*row) for row in W])


def _joints(q, P: Params) -> list[dyn.Joint]:
    return [_SymmetricJoint(j.kind, j.axis, j.point, j.R, j.origin, j.m, j.com, j.inertia)
            for j in system.joints(q, P)]


def _cross_matrix(w) -> ca.SX:
    return ca.vertcat(ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]), ca.horzcat(-w[1], w[0], 0))


# ------------------------------------------------------------------ spatial algebra (world frame)
# Motion vectors m = (w, v): angular velocity and the velocity of the body point at the world
# origin; force vectors f = (n, f): moment about the origin and force; m . f = w.n + v.f.
# Joint k's unit motion S_k = (z_k, p_k x z_k) (revolute). Featherstone's notation.


def _mx(a, b):
    """Motion cross product a x b."""
    return (ca.cross(a[0], b[0]), ca.cross(a[0], b[1]) + ca.cross(a[1], b[0]))


def _fx(a, f):
    """Force cross product a x* f."""
    return (ca.cross(a[0], f[0]) + ca.cross(a[1], f[1]), ca.cross(a[0], f[1]))


def _add(*vs):
    return (sum((v[0] for v in vs[1:]), vs[0][0]), sum((v[1] for v in vs[1:]), vs[0][1]))


def _scale(s, a):
    return (s * a[0], s * a[1])


def _dot(a, b):
    return ca.dot(a[0], b[0]) + ca.dot(a[1], b[1])


def _parallel_axis(m, c):
    """m (|c|^2 1 - c c^T): the shift of a body's inertia from its centre of mass to the origin,
    written as in dynamics.composite_mass_matrix."""
    return m * (ca.dot(c, c) * ca.SX.eye(3) - c @ c.T)


def _inertia_apply(I, m):
    """A spatial inertia (I_O, h, M) about the origin (3x3 rotational inertia about the
    origin, first moment M c, mass) applied to a motion: (I_O w + h x v, M v + w x h), the
    expressions of :func:`dynamics.composite_mass_matrix` (so that the generated code shares
    them)."""
    I_O, h, M = I
    return (I_O @ m[0] + ca.cross(h, m[1]), M * m[1] + ca.cross(m[0], h))


def _inertia_rate(I, vel):
    """d/dt of the spatial inertia (I_O, h, M) of a body moving with the spatial velocity
    vel = (w, v) (= vel x* I - I vel x): (dI_O, dh, 0) with dh = M v + w x h and
    dI_O = [w]x I_O - I_O [w]x + 2 (h.v) 1 - v h^T - h v^T (symmetric, built from 6 entries)."""
    I_O, h, M = I
    w, v = vel
    C = _cross_matrix(w) @ I_O
    hv = ca.dot(h, v)
    d = [[None] * 3 for _ in range(3)]
    for r in range(3):
        for c in range(r, 3):
            # [w]x I_O - I_O [w]x = C + C^T, as I_O [w]x = -([w]x I_O)^T for a symmetric I_O
            d[r][c] = C[r, c] + C[c, r] - v[r] * h[c] - h[r] * v[c] + (2 * hv if r == c else 0)
            d[c][r] = d[r][c]
    return (ca.vertcat(*[ca.horzcat(*row) for row in d]), M * v + ca.cross(w, h), 0)


def _inertia_add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@dataclass
class _Chain:
    """The velocity-dependent part of the RNEA in spatial form (world frame), shared by the bias
    forces and their derivatives: per body k its joint's unit motion S_k, velocity v_k,
    acceleration at zero joint acceleration a0_k (gravity as an upward base acceleration),
    psi_k = v_{k-1} x S_k (the rate of S_k), spatial inertia (I_O, h, M), momentum I_k v_k and
    force f0_k = I_k a0_k + v_k x* I_k v_k."""

    S: list
    psi: list
    vel: list
    acc0: list
    ins: list
    mom: list
    f0: list
    base_acc: tuple

    @staticmethod
    def of(joints: list[dyn.Joint], qd, g) -> "_Chain":
        v_prev = (ca.SX.zeros(3), ca.SX.zeros(3))
        a_prev = (ca.SX.zeros(3), ca.vertcat(0, 0, g))
        ch = _Chain([], [], [], [], [], [], [], a_prev)
        for k, j in enumerate(joints):
            if j.kind != "R":
                raise ValueError("rnea_derivatives: revolute joints only")
            s = (j.axis, ca.cross(j.point, j.axis))
            psi = _mx(v_prev, s)  # = v_k x S_k, the rate of S_k
            v = _add(v_prev, _scale(qd[k], s))
            a = _add(a_prev, _scale(qd[k], psi))
            c = j.com_world()
            I = (j.inertia_world() + _parallel_axis(j.m, c), j.m * c, j.m)
            h = _inertia_apply(I, v)
            ch.S.append(s); ch.psi.append(psi); ch.vel.append(v); ch.acc0.append(a); ch.ins.append(I); ch.mom.append(h)
            ch.f0.append(_add(_inertia_apply(I, a), _fx(v, h)))
            v_prev, a_prev = v, a
        return ch

    def bias(self) -> ca.SX:
        """C qd + g of (2.43): the RNEA at zero joint acceleration, ID_i = S_i . sum_k>=i f0_k."""
        n = len(self.S)
        out, F = [None] * n, None
        for k in reversed(range(n)):
            F = self.f0[k] if F is None else _add(F, self.f0[k])
            out[k] = _dot(self.S[k], F)
        return ca.vertcat(*out)


def rnea_derivatives(ch: _Chain, qdd, F3, pe, joints: list[dyn.Joint]) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Closed-form partial derivatives of the inverse dynamics ``ID = D qdd + C qd + g - J_e^T F``
    (the RNEA of :func:`dynamics.rnea`, revolute joints in a serial chain, the force ``F3`` on
    the last body at the world point ``pe``) at the joint acceleration ``qdd``:
    ``(d ID / d q, d ID / d qd, d ID / d F3)``.

    Derivation (world frame, spatial vectors about the origin): joint j turns the bodies
    k >= j rigidly about S_j, and a rigid motion of everything leaves each ID_i invariant; so
    d/dq_j equals minus the effect of turning what does not move: the velocity v_{j-1} and
    acceleration a_{j-1} (gravity included) of body j-1 and the world-fixed force. With
    psi_j = v_{j-1} x S_j, e_j = v_{j-1} x psi_j - S_j x a_{j-1} and, for the subtree m,
    composite inertia I^C_m, its rate B_m (sum of v_k x* I_k - I_k v_k x), momentum H_m
    and transmitted force F_m:

        d ID_i / d q_j  = S_i . (I^C_m e_j + B_m psi_j + psi_j x* H_m) + [j > i] S_i . (S_j x* F_j)
        d ID_i / d qd_j = S_i . (2 I^C_m psi_j + B_m S_j + S_j x* H_m),          m = max(i, j),

    the world-frame form of Carpentier and Mansard's RNEA derivatives (RSS 2018). For j <= i
    the dot products are taken with S_i's row vectors sigma_i = I^C_i S_i and
    rho_i = B_i S_i - S_i x* H_i, once per row. The external force: ID_i has
    -F . (z_i x (pe - p_i)), whose q_j derivative turns z_i x (pe - p_i) about z_j."""
    S, vel, ins = ch.S, ch.vel, ch.ins
    n = len(S)
    # accelerations a_k = a0_k + A_k with A_k = sum_{l<=k} S_l qdd_l; forces f_k = f0_k + I_k A_k
    acc, frc, A = [], [], None
    for k in range(n):
        sa = _scale(qdd[k], S[k])
        A = sa if A is None else _add(A, sa)
        acc.append(_add(ch.acc0[k], A))
        frc.append(_add(ch.f0[k], _inertia_apply(ins[k], A)))
    # backward pass: composites of the subtree k..n-1; the composite inertia summed exactly as
    # dynamics.composite_mass_matrix does, so that it and I^C_k S_k are shared with D
    Ic, Bc, Hc, Fc = [None] * n, [None] * n, [None] * n, [None] * n
    M, hC, I_OC = ca.SX(0), ca.SX.zeros(3), ca.SX.zeros(3, 3)
    for k in reversed(range(n)):
        j = joints[k]
        c = j.com_world()
        M = M + j.m
        hC = hC + j.m * c
        I_OC = I_OC + j.inertia_world() + _parallel_axis(j.m, c)
        Ic[k] = (I_OC, hC, M)
        B, h, f = _inertia_rate(ins[k], vel[k]), ch.mom[k], frc[k]
        if k == n - 1:
            Bc[k], Hc[k], Fc[k] = B, h, f
        else:
            Bc[k], Hc[k], Fc[k] = _inertia_add(Bc[k + 1], B), _add(Hc[k + 1], h), _add(Fc[k + 1], f)
    dq = ca.SX.zeros(n, n)
    dqd = ca.SX.zeros(n, n)
    psi, e = [], []
    for j in range(n):
        # body j-1's velocity and acceleration; the base is at rest, accelerated upwards by g
        vp = vel[j - 1] if j else (ca.SX.zeros(3), ca.SX.zeros(3))
        ap = acc[j - 1] if j else ch.base_acc
        ps = ch.psi[j]
        psi.append(ps)
        e.append(_add(_mx(vp, ps), _scale(-1, _mx(S[j], ap))))
    for m in range(n):
        sigma = _inertia_apply(Ic[m], S[m])
        rho = _add(_inertia_apply(Bc[m], S[m]), _scale(-1, _fx(S[m], Hc[m])))
        # j < i = m: the row vectors of S_m
        for j in range(m):
            dq[m, j] = _dot(e[j], sigma) + _dot(psi[j], rho)
            dqd[m, j] = 2 * _dot(psi[j], sigma) + _dot(S[j], rho)
        # j = m >= i: one force vector per column (on the diagonal S_m . S_m x* F_m = 0, so the
        # two forms agree and this one is cheaper)
        Phi = _add(_inertia_apply(Ic[m], e[m]), _inertia_apply(Bc[m], psi[m]), _fx(psi[m], Hc[m]),
                   _fx(S[m], Fc[m]))
        Psi = _add(_scale(2, _add(_inertia_apply(Ic[m], psi[m]), _fx(S[m], Hc[m]))), rho)
        for i in range(m + 1):
            dq[i, m] = _dot(S[i], Phi)
            dqd[i, m] = _dot(S[i], Psi)
    # external force: ID_i -= F . c_i, c_i = z_i x (pe - p_i); turning c_i about z_j (j <= i)
    # or pe about z_j (j > i) gives F . (z_min x c_max) = c_max . (F x z_min), symmetric in i, j
    cols = [ca.cross(j.axis, pe - j.point) for j in joints]
    gs = [ca.cross(F3, j.axis) for j in joints]
    for i in range(n):
        for jj in range(n):
            dq[i, jj] = dq[i, jj] - ca.dot(cols[max(i, jj)], gs[min(i, jj)])
    dF = -ca.horzcat(*cols).T
    return dq, dqd, dF


def forward_dynamics_derivatives(q: ca.SX, qd: ca.SX, tau9, F_ext, P: Params,
                                 friction: bool = True, rotor_inertia=None) -> tuple[ca.SX, ...]:
    """``qdd`` of (2.43) for the generalized torque ``tau9`` (9 entries, the input map (2.40)
    already applied) and its partial derivatives ``(qdd, d/dq, d/dqd, d/dtau9, d/dF_ext)``:
    9x9, 9x9, 9x9 (= D^-1) and 9x2. Friction (a function of qd) is included.

    ``rotor_inertia``: optional constant diagonal (7 entries, joints 1..7) added to the mass
    matrix, as in the quasi-static model (4.28) (:mod:`.singular_perturbation`); being
    constant, it changes only the matrix that is inverted, not d ID / d(q, qd)."""
    js = _joints(q, P)
    M = dyn.composite_mass_matrix(js)
    if rotor_inertia is not None:
        M = M + ca.diag(ca.vertcat(*rotor_inertia, 0, 0))
    L, Dg = dyn.ldl_factors(M)
    pe = system.rod_end_position(q, P)
    F3 = system.external_force(F_ext)
    ch = _Chain.of(js, qd, P.g)
    # tau - (C qd + g - J_e^T F): the bias forces of the same spatial pass the derivatives use
    rhs = (ca.vertcat(*[tau9[i] for i in range(N_Q)]) - ch.bias()
           + ca.vertcat(*[ca.dot(F3, ca.cross(j.axis, pe - j.point)) for j in js]))
    dfric = ca.SX.zeros(N_Q, N_Q)
    if friction:
        fr = system.friction_torque(qd, P)
        rhs = rhs + fr
        dfric = ca.jacobian(fr, qd)
    qdd = dyn.ldl_solve(L, Dg, rhs, reciprocal=True)

    dq, dqd, dF = rnea_derivatives(ch, qdd, F3, pe, js)
    dF = dF[:, :2]
    Minv = _ldl_inverse(L, Dg)
    # the signs folded into one negated D^-1 (dfric is diagonal)
    sol = (-Minv) @ ca.horzcat(dq, dqd - ca.diag(ca.diag(dfric)), dF)
    return qdd, sol[:, :N_Q], sol[:, N_Q:2 * N_Q], Minv, sol[:, 2 * N_Q:]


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


def tool_position_jacobian(q: ca.SX, P: Params, z: ca.SX) -> ca.SX:
    """d r / d z of the tool position r = p_0^t (the plants' output) for any z that q depends
    on: the linear part of the tool Jacobian (2.29), column i = z_{i-1} x (r - p_{i-1}) over
    the joint axes the dynamics already has (a tenth of the operations of differentiating the
    Denavit-Hartenberg chain)."""
    r = kin.tool_position(q, P.d)
    js = system.joints(q, P)
    Jv = ca.horzcat(*[ca.cross(js[i].axis, r - js[i].point) for i in range(7)], ca.SX.zeros(3, N_Q - 7))
    return Jv @ ca.jacobian(ca.vertcat(*[q[i] for i in range(N_Q)]), z)


def state_jacobian(xdot: ca.SX, y: ca.SX, z: ca.SX, qdd_rows: slice, J_qdd: ca.SX,
                   J_y: ca.SX | None = None) -> ca.SX:
    """d(xdot; y) / d z with the rows ``qdd_rows`` of xdot (the joint accelerations) taken from
    ``J_qdd``, the output rows from ``J_y`` if given (e.g. :func:`tool_position_jacobian`) and
    every other row from CasADi's automatic Jacobian (they are cheap)."""
    rows = []
    n = xdot.numel()
    start, stop = qdd_rows.start, qdd_rows.stop
    if start:
        rows.append(ca.jacobian(xdot[:start], z))
    rows.append(J_qdd)
    if stop < n:
        rows.append(ca.jacobian(xdot[stop:], z))
    if y.numel():
        rows.append(J_y if J_y is not None else ca.jacobian(y, z))
    return ca.vertcat(*rows)
