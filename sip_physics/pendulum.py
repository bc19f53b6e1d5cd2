"""Spherical pendulum with Cartesian acceleration input (thesis section 2.2).

State x_p = [q8, q9, qd8, qd9, r (3), rd (3)] (2.26), input u_p = rdd (2.2), disturbance
d_p = F_ext = [F_x, F_y] at the rod end (2.18). The tool attachment point moves with the
prescribed r(t) at the fixed orientation (2.3): a chain of three massless prismatic joints
along x0, y0, z0 followed by the pendulum's joints 8 and 9. The Euler-Lagrange equations
(2.20) for q_p are the q_p rows of that chain's dynamics with rdd given.
"""

from __future__ import annotations

import casadi as ca

from . import dynamics as dyn
from . import kinematics as kin
from .parameters import Params

N_X = 10
IDX_Q8, IDX_Q9 = 7, 8  # body indices of the pendulum links in Params (thesis bodies 8, 9)


def joints(r: ca.SX, qp: ca.SX, P: Params) -> list[dyn.Joint]:
    """Prismatic r_x, r_y, r_z (massless) then joints 8 and 9 with bodies 8 and 9."""
    Tt = kin.tool_transform_cartesian(r)
    T8, T9 = kin.pendulum_frames(Tt, qp[0], qp[1], P.d)
    eye = ca.SX.eye(3)
    out = [dyn.Joint("P", eye[:, k], ca.SX.zeros(3), eye, ca.SX.zeros(3)) for k in range(3)]
    out.append(dyn.Joint("R", Tt[:3, 2], Tt[:3, 3], T8[:3, :3], T8[:3, 3],
                         P.m[IDX_Q8], P.com[IDX_Q8], P.inertia_matrix(IDX_Q8)))
    out.append(dyn.Joint("R", T8[:3, 2], T8[:3, 3], T9[:3, :3], T9[:3, 3],
                         P.m[IDX_Q9], P.com[IDX_Q9], P.inertia_matrix(IDX_Q9)))
    return out


def rod_end_position(r, qp, P: Params):
    """p_0,p^e of (2.14)."""
    Tt = kin.tool_transform_cartesian(r)
    return kin.rod_end(kin.pendulum_frames(Tt, qp[0], qp[1], P.d)[-1], P.d)


def pendulum_accelerations(r, rd, qp, qpd, rdd, F_ext, P: Params) -> ca.SX:
    """qdd_p from (2.20) with the disturbance (2.19): D_pp qdd_p = tau_ext,p - (D_pr rdd + h_p),
    plus the (default zero) friction of joints 8 and 9 as in the complete system."""
    js = joints(r, qp, P)
    fe = (ca.vertcat(F_ext[0], F_ext[1], 0), rod_end_position(r, qp, P))
    b = dyn.rnea(js, ca.vertcat(rd, qpd), ca.vertcat(rdd, 0, 0), P.g, fe)[3:]
    Dpp = dyn.composite_mass_matrix(js)[3:, 3:]
    fric = ca.vertcat(*[-P.fv[i] * qpd[k] - P.fc[i] * ca.tanh(qpd[k] / P.fc_eps)
                        for k, i in enumerate((IDX_Q8, IDX_Q9))])
    return dyn.cholesky_solve(Dpp, fric - b)


def state_derivative(x: ca.SX, rdd, F_ext, P: Params) -> ca.SX:
    """f_p of the state-space form (2.25)."""
    qp, qpd, r, rd = x[0:2], x[2:4], x[4:7], x[7:10]
    qpdd = pendulum_accelerations(r, rd, qp, qpd, rdd, F_ext, P)
    return ca.vertcat(qpd, qpdd, rd, rdd)


def energy(x: ca.SX, P: Params) -> ca.SX:
    """Pendulum energy T_p + V_p, (2.16)-(2.17) (conserved when r is at rest, F_ext = 0)."""
    qp, qpd, r, rd = x[0:2], x[2:4], x[4:7], x[7:10]
    js = joints(r, qp, P)
    qd = ca.vertcat(rd, qpd)
    return 0.5 * qd.T @ dyn.composite_mass_matrix(js) @ qd + dyn.potential_energy(js, P.g)


def linearization(P: Params) -> ca.Function:
    """``lin(x, u, d) -> (A, B, Bd)`` of (2.27b-d), to be evaluated at an equilibrium."""
    x = ca.SX.sym("x", N_X)
    u = ca.SX.sym("u", 3)
    d = ca.SX.sym("d", 2)
    f = state_derivative(x, u, d, P)
    return ca.Function("linearization", [x, u, d], [ca.jacobian(f, x), ca.jacobian(f, u), ca.jacobian(f, d)],
                       ["x", "u", "d"], ["A", "B", "Bd"])
