"""Rigid-body dynamics of a serial chain whose body poses are CasADi expressions.

Two equivalent routes, checked against each other and against Pinocchio in the tests:

- the thesis's Lagrangian route: mass matrix (2.35), Coriolis matrix from Christoffel
  symbols (2.36), gravity vector from the potential energy (2.37)-(2.38);
- a recursive Newton-Euler pass (world-frame RNEA) for ``D qdd + C qd + g - J_e^T F_ext``,
  which is much cheaper to evaluate and differentiate; the FMUs and the optimal control
  problem use it, together with a symbolic Cholesky solve for the forward dynamics (2.43).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca


@dataclass
class Joint:
    """One joint and the body it carries.

    ``axis``/``point``: world-frame joint axis (unit) and a point on it; ``R``/``origin``:
    world pose of the body frame; ``m``, ``com`` (body frame), ``inertia`` (3x3 about the
    centre of mass, body frame). ``kind`` is ``"R"`` (revolute) or ``"P"`` (prismatic).
    """

    kind: str
    axis: ca.SX
    point: ca.SX
    R: ca.SX
    origin: ca.SX
    m: object = 0.0
    com: object = (0.0, 0.0, 0.0)
    inertia: object = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def com_world(self) -> ca.SX:
        return self.origin + self.R @ ca.vertcat(*self.com)

    def inertia_world(self) -> ca.SX:
        I = ca.SX(3, 3)
        for r in range(3):
            for c in range(3):
                I[r, c] = self.inertia[r][c]
        return self.R @ I @ self.R.T


def angular_jacobian(joints: list[Joint], k: int) -> ca.SX:
    """3xn angular velocity Jacobian of body k, eq. (2.34): the revolute axes up to k."""
    cols = [j.axis if (i <= k and j.kind == "R") else ca.SX.zeros(3) for i, j in enumerate(joints)]
    return ca.horzcat(*cols)


def mass_matrix(joints: list[Joint], q: ca.SX) -> ca.SX:
    """Mass matrix, eq. (2.35): sum of m J_v^T J_v + J_w^T R I R^T J_w over the bodies."""
    n = q.numel()
    D = ca.SX.zeros(n, n)
    for k, j in enumerate(joints):
        if _is_zero(j.m):
            continue
        Jv = ca.jacobian(j.com_world(), q)
        Jw = angular_jacobian(joints, k)
        D += j.m * (Jv.T @ Jv) + Jw.T @ j.inertia_world() @ Jw
    return D


def composite_mass_matrix(joints: list[Joint]) -> ca.SX:
    """The mass matrix (2.35) by the composite-rigid-body algorithm (about 6x cheaper).

    Spatial quantities about the world origin: a subtree j with mass M, first moment h and
    rotational inertia I_O, moved by joint j's unit motion S_j = (z_j, p_j x z_j) for a revolute
    joint or (0, z_j) for a prismatic one, produces the spatial force f_j = I^C_j S_j;
    D[i, j] = S_i . f_j for every i <= j.
    """
    n = len(joints)
    motion = []
    for j in joints:
        if j.kind == "R":
            motion.append((j.axis, ca.cross(j.point, j.axis)))
        else:
            motion.append((ca.SX.zeros(3), j.axis))
    M, h, I_O = ca.SX(0), ca.SX.zeros(3), ca.SX.zeros(3, 3)
    D = ca.SX.zeros(n, n)
    for k in reversed(range(n)):
        j = joints[k]
        if not _is_zero(j.m):
            c = j.com_world()
            M = M + j.m
            h = h + j.m * c
            I_O = I_O + j.inertia_world() + j.m * (ca.dot(c, c) * ca.SX.eye(3) - c @ c.T)
        w, v = motion[k]
        lin = M * v + ca.cross(w, h)          # linear momentum
        ang = I_O @ w + ca.cross(h, v)        # angular momentum about the origin
        for i in range(k + 1):
            wi, vi = motion[i]
            D[i, k] = ca.dot(wi, ang) + ca.dot(vi, lin)
            D[k, i] = D[i, k]
    return D


def potential_energy(joints: list[Joint], g) -> ca.SX:
    """Potential energy V, eq. (2.37) (gravity along -z0)."""
    return sum((j.m * g * j.com_world()[2] for j in joints if not _is_zero(j.m)), ca.SX(0))


def gravity_vector(joints: list[Joint], q: ca.SX, g) -> ca.SX:
    """Gravity vector g(q) = (dV/dq)^T, eq. (2.38)."""
    return ca.gradient(potential_energy(joints, g), q)


def coriolis_matrix(D: ca.SX, q: ca.SX, qd: ca.SX) -> ca.SX:
    """Coriolis matrix from the Christoffel symbols of D, eq. (2.36)."""
    n = q.numel()
    dD = [ca.jacobian(D[:, j], q) for j in range(n)]  # dD[j][k, i] = d D[k, j] / d q_i
    C = ca.SX.zeros(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = sum(0.5 * (dD[j][k, i] + dD[i][k, j] - dD[j][i, k]) * qd[i] for i in range(n))
    return C


def rnea(joints: list[Joint], qd: ca.SX, qdd: ca.SX, g, f_ext=None) -> ca.SX:
    """Generalized forces ``D qdd + C qd + g - J_e^T F`` by recursive Newton-Euler.

    World-frame formulation; gravity enters as an upward base acceleration. ``f_ext`` is an
    optional ``(F, point)`` pair: a force on the last body acting at a world point (2.41).
    """
    w = ca.SX.zeros(3)       # angular velocity of the current body
    dw = ca.SX.zeros(3)      # angular acceleration
    a_ref = ca.vertcat(0, 0, g)  # acceleration of ref_point as a point of the current body
    ref_point = ca.SX.zeros(3)
    bodies = []
    for k, j in enumerate(joints):
        # acceleration of the joint point as a point of the parent body
        r = j.point - ref_point
        a_p = a_ref + ca.cross(dw, r) + ca.cross(w, ca.cross(w, r))
        if j.kind == "R":
            dw = dw + j.axis * qdd[k] + ca.cross(w, j.axis * qd[k])
            w = w + j.axis * qd[k]
        else:  # prismatic: Coriolis and relative acceleration along the axis
            a_p = a_p + 2 * ca.cross(w, j.axis * qd[k]) + j.axis * qdd[k]
        a_ref, ref_point = a_p, j.point
        c = j.com_world()
        rc = c - j.point
        a_c = a_ref + ca.cross(dw, rc) + ca.cross(w, ca.cross(w, rc))
        if _is_zero(j.m):
            F, N = ca.SX.zeros(3), ca.SX.zeros(3)
        else:
            Iw = j.inertia_world()
            F = j.m * a_c
            N = Iw @ dw + ca.cross(w, Iw @ w)
        bodies.append((F, N, c))

    tau = [None] * len(joints)
    f = ca.SX.zeros(3)
    n = ca.SX.zeros(3)
    child_point = None
    for k in reversed(range(len(joints))):
        j = joints[k]
        F, N, c = bodies[k]
        n_new = N + ca.cross(c - j.point, F) + n
        if child_point is not None:
            n_new += ca.cross(child_point - j.point, f)
        f = F + f
        if k == len(joints) - 1 and f_ext is not None:
            Fe, pe = f_ext
            f = f - Fe
            n_new = n_new - ca.cross(pe - j.point, Fe)
        n = n_new
        child_point = j.point
        tau[k] = ca.dot(j.axis, n) if j.kind == "R" else ca.dot(j.axis, f)
    return ca.vertcat(*tau)


def ldl_factors(M: ca.SX) -> tuple[list, list]:
    """Unrolled LDL^T factors of a symmetric positive (semi-)definite M: the strictly lower
    entries ``L[i][k]`` (k < i; the unit diagonal is not stored) and the pivots ``Dg``."""
    n = M.shape[0]
    L = [[None] * n for _ in range(n)]
    Dg = [None] * n
    for i in range(n):
        for k in range(i + 1):
            s = M[i, k] - sum((L[i][m] * L[k][m] * Dg[m] for m in range(k)), ca.SX(0))
            if k == i:
                Dg[i] = s
            else:
                L[i][k] = s / Dg[k]
    return L, Dg


def ldl_solve(L: list, Dg: list, B: ca.SX, *, reciprocal: bool = False) -> ca.SX:
    """Solve ``L diag(Dg) L^T X = B`` (factors of :func:`ldl_factors`) for a matrix ``B``, column
    by column. ``reciprocal``: one division per pivot, shared by every column, then products
    (the Jacobian's many right-hand sides); else one division per pivot and column."""
    n = len(Dg)
    inv = [1 / d for d in Dg] if reciprocal else None
    cols = []
    for c in range(B.shape[1]):
        y = [None] * n
        for i in range(n):
            y[i] = B[i, c] - sum((L[i][m] * y[m] for m in range(i)), ca.SX(0))
        x = [None] * n
        for i in reversed(range(n)):
            scaled = y[i] * inv[i] if reciprocal else y[i] / Dg[i]
            x[i] = scaled - sum((L[m][i] * x[m] for m in range(i + 1, n)), ca.SX(0))
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)


def cholesky_solve(M: ca.SX, b: ca.SX) -> ca.SX:
    """Solve M x = b for symmetric positive definite M with an unrolled LDL^T factorization.

    Cheaper than CasADi's symbolic QR and exact for the small dense mass matrices here.
    """
    L, Dg = ldl_factors(M)
    return ldl_solve(L, Dg, b)


def _is_zero(v) -> bool:
    return isinstance(v, (int, float)) and v == 0
