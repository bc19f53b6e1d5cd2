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


def _sym6(M) -> ca.SX:
    return ca.vertcat(M[0, 0], M[1, 1], M[2, 2], M[0, 1], M[0, 2], M[1, 2])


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


def _sym_mul(I6, w):
    """I w for a symmetric 3x3 given by its entries (xx yy zz xy xz yz)."""
    return ca.vertcat(I6[0] * w[0] + I6[3] * w[1] + I6[4] * w[2],
                      I6[3] * w[0] + I6[1] * w[1] + I6[5] * w[2],
                      I6[4] * w[0] + I6[5] * w[1] + I6[2] * w[2])


def _inertia_apply(I, m):
    """A spatial inertia (I_O, h, M) about the origin (rotational inertia about the origin,
    first moment M c, mass) applied to a motion: (I_O w + h x v, M v + w x h)."""
    I_O, h, M = I
    return (_sym_mul(I_O, m[0]) + ca.cross(h, m[1]), M * m[1] + ca.cross(m[0], h))


def _inertia_rate(I, vel):
    """d/dt of the spatial inertia (I_O, h, M) of a body moving with the spatial velocity
    vel = (w, v) (= vel x* I - I vel x): (dI_O, dh, 0) with dh = M v + w x h and
    dI_O = [w]x I_O - I_O [w]x + 2 (h.v) 1 - v h^T - h v^T."""
    I_O, h, M = I
    w, v = vel
    A = ca.vertcat(ca.horzcat(I_O[0], I_O[3], I_O[4]), ca.horzcat(I_O[3], I_O[1], I_O[5]),
                   ca.horzcat(I_O[4], I_O[5], I_O[2]))
    C = _cross_matrix(w) @ A
    R = C + C.T  # [w]x A - A [w]x, as A [w]x = -([w]x A)^T for a symmetric A
    hv = ca.dot(h, v)
    dI = ca.vertcat(R[0, 0] + 2 * hv - 2 * v[0] * h[0], R[1, 1] + 2 * hv - 2 * v[1] * h[1],
                    R[2, 2] + 2 * hv - 2 * v[2] * h[2], R[0, 1] - v[0] * h[1] - h[0] * v[1],
                    R[0, 2] - v[0] * h[2] - h[0] * v[2], R[1, 2] - v[1] * h[2] - h[1] * v[2])
    return (dI, M * v + ca.cross(w, h), 0)


def _inertia_add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def rnea_derivatives(joints: list[dyn.Joint], qd, qdd, g, F3, pe) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Closed-form partial derivatives of the inverse dynamics ``ID = D qdd + C qd + g - J_e^T F``
    (the RNEA of :func:`dynamics.rnea`, revolute joints in a serial chain, the force ``F3`` on
    the last body at the world point ``pe``): ``(d ID / d q, d ID / d qd, d ID / d F3)``.

    Derivation (world frame, spatial vectors about the origin): joint j turns the bodies
    k >= j rigidly about S_j, and a rigid motion of everything leaves each ID_i invariant; so
    d/dq_j equals minus the effect of turning what does not move: the velocity v_{j-1} and
    acceleration a_{j-1} (gravity included) of body j-1 and the world-fixed force. With
    psi_j = v_{j-1} x S_j, e_j = v_{j-1} x psi_j - S_j x a_{j-1} and, for the subtree m,
    composite inertia I^C_m, its rate B_m (sum of vel_k x* I_k - I_k vel_k x), momentum H_m
    and transmitted force F_m:

        d ID_i / d q_j  = S_i . (I^C_m e_j + B_m psi_j + psi_j x* H_m) + [j > i] S_i . (S_j x* F_j)
        d ID_i / d qd_j = S_i . (2 I^C_m psi_j + B_m S_j + S_j x* H_m),          m = max(i, j),

    the world-frame form of Carpentier and Mansard's RNEA derivatives (RSS 2018). For j <= i
    the dot products are taken with S_i's row vectors sigma_i = I^C_i S_i and
    rho_i = B_i S_i - S_i x* H_i, once per row. The external force: ID_i has
    -F . (z_i x (pe - p_i)), whose q_j derivative turns z_i x (pe - p_i) about z_j."""
    n = len(joints)
    S, vel, acc, ins = [], [], [], []
    v_prev = (ca.SX.zeros(3), ca.SX.zeros(3))
    a_prev = (ca.SX.zeros(3), ca.vertcat(0, 0, g))
    before = []  # (v_{k-1}, a_{k-1})
    for k, j in enumerate(joints):
        if j.kind != "R":
            raise ValueError("rnea_derivatives: revolute joints only")
        s = (j.axis, ca.cross(j.point, j.axis))
        sq = _scale(qd[k], s)
        v = _add(v_prev, sq)
        a = _add(a_prev, _scale(qdd[k], s), _mx(v, sq))
        c = j.com_world()
        I_O = _sym6(j.inertia_world()) + j.m * ca.vertcat(
            c[1] ** 2 + c[2] ** 2, c[0] ** 2 + c[2] ** 2, c[0] ** 2 + c[1] ** 2,
            -c[0] * c[1], -c[0] * c[2], -c[1] * c[2])
        S.append(s); before.append((v_prev, a_prev)); vel.append(v); acc.append(a)
        ins.append((I_O, j.m * c, j.m))
        v_prev, a_prev = v, a
    # backward pass: composites of the subtree k..n-1
    Ic, Bc, Hc, Fc = [None] * n, [None] * n, [None] * n, [None] * n
    for k in reversed(range(n)):
        I = ins[k]
        h = _inertia_apply(I, vel[k])
        f = _add(_inertia_apply(I, acc[k]), _fx(vel[k], h))
        B = _inertia_rate(I, vel[k])
        if k == n - 1:
            Ic[k], Bc[k], Hc[k], Fc[k] = I, B, h, f
        else:
            Ic[k], Bc[k], Hc[k], Fc[k] = (_inertia_add(Ic[k + 1], I), _inertia_add(Bc[k + 1], B),
                                          _add(Hc[k + 1], h), _add(Fc[k + 1], f))
    dq = ca.SX.zeros(n, n)
    dqd = ca.SX.zeros(n, n)
    psi, e = [], []
    for j in range(n):
        vp, ap = before[j]
        ps = _mx(vp, S[j])
        psi.append(ps)
        e.append(_add(_mx(vp, ps), _scale(-1, _mx(S[j], ap))))
    for m in range(n):
        sigma = _inertia_apply(Ic[m], S[m])
        rho = _add(_inertia_apply(Bc[m], S[m]), _scale(-1, _fx(S[m], Hc[m])))
        # j <= i = m: the row vectors of S_m
        for j in range(m + 1):
            dq[m, j] = _dot(e[j], sigma) + _dot(psi[j], rho)
            dqd[m, j] = 2 * _dot(psi[j], sigma) + _dot(S[j], rho)
        # j = m > i: one force vector per column
        Phi = _add(_inertia_apply(Ic[m], e[m]), _inertia_apply(Bc[m], psi[m]), _fx(psi[m], Hc[m]),
                   _fx(S[m], Fc[m]))
        Psi = _add(_scale(2, _inertia_apply(Ic[m], psi[m])), rho, _scale(2, _fx(S[m], Hc[m])))
        for i in range(m):
            dq[i, m] = _dot(S[i], Phi)
            dqd[i, m] = _dot(S[i], Psi)
    # external force: ID_i -= F . c_i, c_i = z_i x (pe - p_i)
    cols = [ca.cross(j.axis, pe - j.point) for j in joints]
    for i in range(n):
        for jj in range(n):
            zc = ca.cross(joints[jj].axis, cols[i]) if jj <= i else ca.cross(joints[i].axis, cols[jj])
            dq[i, jj] = dq[i, jj] - ca.dot(F3, zc)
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
    js = system.joints(q, P)
    M = dyn.composite_mass_matrix(js)
    if rotor_inertia is not None:
        M = M + ca.diag(ca.vertcat(*rotor_inertia, 0, 0))
    L, Dg = dyn.ldl_factors(M)
    pe = system.rod_end_position(q, P)
    rhs = ca.vertcat(*[tau9[i] for i in range(N_Q)]) - dyn.rnea(js, qd, ca.SX.zeros(N_Q), P.g, (system.external_force(F_ext), pe))
    dfric = ca.SX.zeros(N_Q, N_Q)
    if friction:
        fr = system.friction_torque(qd, P)
        rhs = rhs + fr
        dfric = ca.jacobian(fr, qd)
    qdd = _ldl_solve(L, Dg, rhs)

    F3 = system.external_force(F_ext)
    dq, dqd, dF = rnea_derivatives(js, qd, qdd, P.g, F3, pe)
    dF = dF[:, :2]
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
