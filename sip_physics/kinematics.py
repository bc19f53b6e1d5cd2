"""Denavit-Hartenberg kinematics of the robot, the pendulum and the complete system.

Thesis section 2.2.2 (Table 2.1), 2.3 (Table 2.2) and 2.4.1 (Table 2.3). All functions work
on floats/numpy and on CasADi SX; positions and rotations are CasADi matrices.
"""

from __future__ import annotations

import math

import casadi as ca

PI = math.pi


def dh_transform(a, alpha, b, theta) -> ca.SX:
    """Homogeneous DH transform T(a, alpha, b, theta), eq. (2.4)."""
    ct, st = ca.cos(theta), ca.sin(theta)
    ca_, sa = ca.cos(alpha), ca.sin(alpha)
    return ca.vertcat(
        ca.horzcat(ct, -st * ca_, st * sa, ct * a),
        ca.horzcat(st, ct * ca_, -ct * sa, st * a),
        ca.horzcat(0, sa, ca_, b),
        ca.horzcat(0, 0, 0, 1),
    )


def robot_dh_table(d) -> list[tuple]:
    """Rows (a, alpha, b, theta offset) of Table 2.2 for joints 1..7 (theta_i = q_i + offset)."""
    return [
        (0, PI / 2, 0, 0),
        (0, -PI / 2, 0, 0),
        (0, -PI / 2, d[0], 0),
        (0, PI / 2, 0, 0),
        (0, PI / 2, d[1], 0),
        (0, -PI / 2, 0, 0),
        (0, 0, 0, 0),
    ]


def pendulum_dh_table(d) -> list[tuple]:
    """Rows (a, alpha, b, theta offset) of Table 2.1 for joints 8 and 9."""
    return [(0, PI / 2, d[3], 0), (0, PI / 2, 0, -PI / 2)]


def tool_transform_robot(d) -> ca.SX:
    """Row t of Table 2.2: from DH frame 7 to the tool attachment point (flange)."""
    return dh_transform(0, 0, d[2], 0)


def tool_transform_cartesian(r) -> ca.SX:
    """Pose of the tool attachment point in the pendulum-only model, eq. (2.3)."""
    return ca.vertcat(
        ca.horzcat(0, 0, 1, r[0]),
        ca.horzcat(0, 1, 0, r[1]),
        ca.horzcat(-1, 0, 0, r[2]),
        ca.horzcat(0, 0, 0, 1),
    )


def chain(T_base, rows, q) -> list[ca.SX]:
    """Compose the DH rows onto ``T_base``; returns the frame after each row."""
    frames, T = [], T_base
    for (a, alpha, b, offset), qi in zip(rows, q):
        T = T @ dh_transform(a, alpha, b, qi + offset)
        frames.append(T)
    return frames


def robot_frames(q, d) -> list[ca.SX]:
    """Frames 1..7 and t of the robot (Table 2.2) for joint angles q[0..6], base frame 0."""
    frames = chain(ca.SX.eye(4), robot_dh_table(d), [q[k] for k in range(7)])
    return frames + [frames[-1] @ tool_transform_robot(d)]


def pendulum_frames(T_tool, q8, q9, d) -> list[ca.SX]:
    """Frames 8 and 9 on top of the tool frame (Table 2.1, eqs. 2.5a-b)."""
    return chain(T_tool, pendulum_dh_table(d), [q8, q9])


def rod_end(T9, d):
    """Position of the end of the rod, eqs. (2.14a-c)."""
    return T9[:3, :3] @ ca.vertcat(0, 0, d[4]) + T9[:3, 3]


def system_frames(q, d) -> list[ca.SX]:
    """Frames 1..7, t, 8, 9 of the complete system (Table 2.3), q = q_s (9 entries)."""
    rf = robot_frames(q, d)
    return rf + pendulum_frames(rf[-1], q[7], q[8], d)


def tool_position(q, d):
    """r = p_0^t, the tool attachment point of the robot, for q_r (7 entries)."""
    return robot_frames(q, d)[-1][:3, 3]


def tool_jacobian(q, d) -> ca.SX:
    """6x7 tool Jacobian J_0,r^t of eq. (2.29): linear part dp/dq, angular part from the
    joint axes (the geometric form of d omega / d qdot for revolute joints). ``q`` must be an
    SX symbol (7 or 9 entries; only the first 7 enter)."""
    frames = robot_frames(q, d)
    p = frames[-1][:3, 3]
    Jv = ca.jacobian(p, q[:7])
    axes = [ca.SX([0, 0, 1])] + [frames[k][:3, 2] for k in range(6)]
    Jw = ca.horzcat(*axes)
    return ca.vertcat(Jv, Jw)


def tool_jacobian_dot(q, qd, d) -> ca.SX:
    """Time derivative of the tool Jacobian, sum_j dJ/dq_j qd_j (used in 3.16, 4.19b)."""
    J = tool_jacobian(q, d)
    Jdot = ca.jtimes(ca.vec(J), q, qd)
    return ca.reshape(Jdot, J.shape[0], J.shape[1])


def orientation_error_quaternion(R, R_d):
    """Unit quaternion {eta, eps} of the orientation error R R_d^T (used in 4.20).

    Uses the trace form, valid away from 180 deg errors (the controllers operate at small errors).
    """
    E = R @ R_d.T
    eta = 0.5 * ca.sqrt(1 + E[0, 0] + E[1, 1] + E[2, 2])
    eps = ca.vertcat(E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]) / (4 * eta)
    return eta, eps
