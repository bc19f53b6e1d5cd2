"""Discrete-time control laws as CasADi expressions: shared helpers.

Every controller of the project (TVLQR, cascade, supervisor, sensors, disturbance) is a
sampled :class:`fmu_build.contract.Component`: at the sample instant ``t_k`` it maps the state
``xd_k``, the inputs ``u_k``, the parameters ``p`` and (TVLQR only) one row ``w_k`` of a
per-sample data table to

    y_k       = h(t_k, xd_k, u_k, p, w_k)      (outputs, read by the master at t_k)
    xd_{k+1}  = f(t_k, xd_k, u_k, p, w_k)      (state after the step t_k -> t_k + Ts)

with ``xd_0 = xd0(p)``. :meth:`Component.function` gives the CasADi function
``step(t, xd, u, p, w) -> (y, xd_next)`` whose generated C is the body of a Co-Simulation
FMU's doStep. Variables are declared with :class:`fmu_build.contract.Signals` and follow the
structured naming convention of DESIGN.md 3 (``q[1]``, ``K0[3]``, ``K[2,5]``); parameters are
selected by :func:`fmu_build.contract.select_parameters`, checks declared with
:mod:`fmu_build.checks`.

The modules :mod:`tvlqr_law`, :mod:`cascade_law`, :mod:`supervisor`, :mod:`sensors` and
:mod:`disturbance` each build one law and provide a numpy reference implementation of the
same equations (written independently of the CasADi code) that the tests compare against.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from fmu_build.contract import SAMPLED, Component, Signals, select_parameters
from sip_physics.parameters import ParameterSet, validity_conditions

__all__ = ["ANGLE", "NumericModel", "RATE", "sampled_law", "unpack"]

# Joints 8 and 9 of the measured/desired vectors are the pendulum's two angles (Table 2.1)
ANGLE = {8: "pendulum angle 1, about the tool axis", 9: "pendulum angle 2"}
RATE = {8: "rate of pendulum angle 1", 9: "rate of pendulum angle 2"}


def sampled_law(name: str, description: str, Ts: float, t: ca.SX, xs: Signals, u: Signals, p: Signals,
                ys: Signals, y: ca.SX, xd_next: ca.SX, *, P=None, checks=(), table=None,
                xd0: ca.SX | None = None, notes=()) -> Component:
    """The sampled component of a law: parameters pruned to what ``y`` and ``xd_next`` use
    (the law's own always stay), the physics' checks on the kept model parameters ``P``."""
    p_sym, p_vars, all_checks = select_parameters(
        p, [y, xd_next], model_checks=validity_conditions(P) if P is not None else (), checks=checks)
    return Component(
        name=name, description=description, kind=SAMPLED, Ts=Ts, t=t, x=xs.sym, u=u.sym, p=p_sym,
        y=y, x_next=xd_next, x0=(ca.SX(xs.starts()) if xs.vars else ca.SX(0, 1)) if xd0 is None else xd0, states=xs.vars,
        inputs=u.vars, outputs=ys.vars, parameters=p_vars, checks=all_checks, table=table,
        sources=dict(p.sources), notes=list(notes))


def unpack(variables: list[Var], values) -> dict[str, object]:
    """Group a flat vector by base name: ``{"K0": array(6), "use_coriolis": float, ...}``."""
    groups: dict[str, list[float]] = {}
    scalar: dict[str, bool] = {}
    for v, x in zip(variables, np.asarray(values, float)):
        base = v.name.split("[")[0]
        groups.setdefault(base, []).append(float(x))
        scalar[base] = "[" not in v.name
    return {k: (vals[0] if scalar[k] else np.array(vals)) for k, vals in groups.items()}


class NumericModel:
    """Numeric model quantities for the numpy reference implementations of the laws.

    Built from the model's Lagrangian route (mass matrix 2.35, Coriolis matrix 2.36 from
    Christoffel symbols, gravity 2.38 from the potential energy), not from the recursive
    Newton-Euler pass the CasADi laws use, so the references are independent of that choice.
    """

    def __init__(self, pset: ParameterSet):
        from dataclasses import replace

        from sip_physics import kinematics as kin
        from sip_physics import system

        P = pset.params
        q = ca.SX.sym("q", 9)
        qd = ca.SX.sym("qd", 9)
        m = list(P.m)
        m[7] = m[8] = 0.0
        Pr = replace(P, m=m)
        self._f = {
            "D": ca.Function("D", [q], [system.mass_matrix(q, P)]),
            "C": ca.Function("C", [q, qd], [system.coriolis_matrix(q, qd, P)]),
            "g": ca.Function("g", [q], [system.gravity_vector(q, P)]),
            "g_r": ca.Function("g_r", [q], [system.gravity_vector(q, Pr)[:7]]),
            "T": ca.Function("T", [q], [system.tool_pose(q, P)]),
            "J": ca.Function("J", [q], [kin.tool_jacobian(q, P.d)]),
            "Jdot": ca.Function("Jdot", [q, qd], [kin.tool_jacobian_dot(q, qd, P.d)]),
        }

    def _eval(self, key, *args):
        return np.array(self._f[key](*[np.asarray(a, float) for a in args]))

    def mass_matrix(self, q):
        return self._eval("D", q)

    def coriolis_matrix(self, q, qd):
        return self._eval("C", q, qd)

    def gravity(self, q):
        return self._eval("g", q).ravel()

    def robot_gravity(self, q):
        return self._eval("g_r", q).ravel()

    def tool_pose(self, q):
        return self._eval("T", np.r_[np.asarray(q, float)[:7], 0.0, 0.0])

    def tool_jacobian(self, q):
        return self._eval("J", np.r_[np.asarray(q, float)[:7], 0.0, 0.0])

    def tool_jacobian_dot(self, q, qd):
        return self._eval("Jdot", np.r_[np.asarray(q, float)[:7], 0.0, 0.0], np.r_[np.asarray(qd, float)[:7], 0.0, 0.0])
