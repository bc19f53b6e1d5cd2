"""The physical limit of the closed loop (issue 18 item 3): the largest recoverable push and
the shortest swing-up within the robot's limits (Table A.1), by optimal control.

Both questions are answered with one direct-collocation formulation, the one of step 3 of
the swing-up pipeline (:mod:`.ocp_full`): per node ``z = [q; qd; qdd; u]``, trapezoidal
collocation (3.11) of ``[q; qd]' = [qd; qdd]``, the equations of motion as an implicit
residual ``r(q, qd, qdd, u, F_ext) = 0`` at every node (for the robot: inverse dynamics
(2.42) minus ``[tau; 0; 0]``), and the limits of Table A.1 as bounds on ``q``, ``qd``, ``u``.

**Largest push** (:class:`RecoveryOCP`). A pulse ``F_ext = F e`` (``e`` one of +-x0, +-y0) acts
on the rod end for ``pulse_s`` = 50 ms (5.3) on the balanced system at r0 (robot at (3.22),
pendulum upright, at rest). During the pulse the robot is held (its joint accelerations are
zero: the pushed state is the state at the end of the pulse, from the balanced posture);
from then on any torque within the limits may be applied. The pendulum is recovered when,
at the end of the horizon, it is upright and the whole system is at rest (``qd = qdd = 0``;
the robot's posture is free within its angle limits). Optionally the tool attachment point
``r`` stays within ``travel_m`` of r0 (Euclidean distance, at every node). The limit is the
largest ``F`` for which this is feasible: :meth:`RecoveryOCP.maximize` solves it directly (F
a decision variable, objective -F), :func:`bisect_impulse` brackets it by bisection on
fixed-``F`` feasibility problems, from the pushed state.

**Reduced model** (:func:`planar_model`): the planar linearized pendulum on a base with
bounded acceleration ``|a| <= A``, ``theta'' = omega^2 (theta - a/g) + (l_F / I) F``. Its
recoverable set is known in closed form (the capture condition ``|theta + theta'/omega| <=
A/g``), so is its largest push (:func:`planar_max_force`); the same OCP code run on it must
reproduce that number.

**Shortest swing-up** (:class:`MinTimeSwingUp`): the swing-up of 3.3 from the hanging rest
state (3.26a) to the upright rest state (3.26b) with the final time ``t1`` a decision
variable and the objective ``t1`` (the thesis's first future work, chapter 7).
"""

from __future__ import annotations

import math
import platform
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from sip_physics import kinematics as kin
from sip_physics import system
from sip_physics.parameters import ParameterSet, load_parameter_set

from .ocp_common import SolverFailure, ipopt_options, solve_ipopt

PULSE_S = 0.05  # push duration (thesis 5.3: 50 ms pulses)
PULSE_STEPS = 10  # RK4 steps of the pulse (5 ms; omega h = 0.04, relative error ~1e-8)
DIRECTIONS = {"+x": (1.0, 0.0), "-x": (-1.0, 0.0), "+y": (0.0, 1.0), "-y": (0.0, -1.0)}
TRAVEL_M = 0.1  # tool-travel bound of issue 24's independent estimate (0.1 m)
# The pendulum must not fall over: |q8|, |q9| <= 90 deg throughout (a catch). Without it the
# robot lets the pendulum fall and swings it up again (a swing-up takes about 0.2 s within
# Table A.1, see MinTimeSwingUp), and every push up to tens of N is "recoverable".
PENDULUM_MAX = math.pi / 2
LIMIT_IPOPT = {"tol": 1e-6, "max_iter": 3000, "constr_viol_tol": 1e-8, "mu_strategy": "adaptive"}
# nlpsol options: expand the MX graph (mapped node functions, the RK4 pulse) to SX before
# differentiation: 3.5x faster iterations for some 40 s of building (measured at 20 nodes)
NLP_OPTIONS = {"expand": True}


@dataclass
class Model:
    """A second-order model ``r(q, qd, qdd, u, F) = 0`` (``nq`` equations) with its bounds.

    ``held``: coordinates whose accelerations are zero during the pulse (the robot held);
    ``upright``: coordinates that are zero at the end (the pendulum); ``travel``: the squared
    distance of the tool (or base) from its start, a function of ``q`` (``None``: no travel
    bound possible); ``q_start``: the balanced start posture (at rest); ``u_start``: the input
    that holds it there.
    """

    name: str
    residual: ca.Function  # (q, qd, qdd, u, F[2]) -> r [nq]
    q_bounds: tuple[np.ndarray, np.ndarray]
    qd_bounds: tuple[np.ndarray, np.ndarray]
    u_bounds: tuple[np.ndarray, np.ndarray]
    held: list[int]
    upright: list[int]
    q_start: np.ndarray
    u_start: np.ndarray
    travel: ca.Function | None = None
    u_scale: np.ndarray | None = None

    @property
    def nq(self) -> int:
        return int(self.q_start.size)

    @property
    def nu(self) -> int:
        return int(self.u_start.size)

    @property
    def nz(self) -> int:
        return 3 * self.nq + self.nu


# ------------------------------------------------------------------ models


def robot_model(pset: ParameterSet | None = None) -> Model:
    """The rigid 9-DOF system (2.42) with Table A.1's limits, balanced upright at (3.22)."""
    pset = pset or load_parameter_set()
    P = pset.params
    q, qd, qdd = ca.SX.sym("q", 9), ca.SX.sym("qd", 9), ca.SX.sym("qdd", 9)
    tau, F = ca.SX.sym("tau", 7), ca.SX.sym("F", 2)
    r = system.inverse_dynamics(q, qd, qdd, F, P) - ca.vertcat(tau, 0, 0)
    res = ca.Function("robot_residual", [q, qd, qdd, tau, F], [r], {"cse": True})
    q_start = np.r_[pset.q0[:7], 0.0, 0.0]
    r0 = np.array(ca.Function("fk", [q], [kin.tool_position(q, P.d)])(q_start)).ravel()
    d = kin.tool_position(q, P.d) - r0
    travel = ca.Function("travel2", [q], [ca.dot(d, d)])
    g = np.array(ca.Function("g", [q], [system.gravity_vector(q, P)])(q_start)).ravel()
    inf2 = np.full(2, np.inf)
    return Model("robot", res,
                 q_bounds=(np.r_[-pset.q_limit, -inf2], np.r_[pset.q_limit, inf2]),
                 qd_bounds=(np.r_[-pset.qd_limit, -inf2], np.r_[pset.qd_limit, inf2]),
                 u_bounds=(-pset.tau_limit.copy(), pset.tau_limit.copy()),
                 held=list(range(7)), upright=[7, 8], q_start=q_start, u_start=g[:7], travel=travel,
                 u_scale=pset.tau_limit.copy())


@dataclass
class PlanarParameters:
    """Planar pendulum about one axis at the upright posture: ``I`` (kg m^2, about the pivot),
    ``mgl`` (N m/rad, gravity stiffness m g l_c), ``l_F`` (m, lever of the rod-end force),
    ``g``."""

    I: float
    mgl: float
    l_F: float
    g: float = 9.81
    source: str = ""

    @property
    def omega(self) -> float:
        return math.sqrt(self.mgl / self.I)


def planar_parameters(pset: ParameterSet | None = None, direction: str = "+x") -> PlanarParameters:
    """The reduced model's numbers from the full model at the balanced posture, robot locked:
    the pendulum joint j the push along ``direction`` drives (largest |J_F^T e|), ``I`` =
    D_jj, ``mgl`` = -dg_j/dq_j, ``l_F`` = |J_F^T e|_j (per unit force)."""
    pset = pset or load_parameter_set()
    P = pset.params
    q = ca.SX.sym("q", 9)
    q_up = np.r_[pset.q0[:7], 0.0, 0.0]
    D = np.array(ca.Function("D", [q], [system.mass_matrix(q, P)])(q_up))
    K = np.array(ca.Function("K", [q], [ca.jacobian(system.gravity_vector(q, P), q)])(q_up))
    J = np.array(ca.Function("J", [q], [ca.jacobian(system.rod_end_position(q, P), q)])(q_up))
    e = np.r_[DIRECTIONS[direction], 0.0]
    gen = J.T @ e
    j = 7 + int(np.argmax(np.abs(gen[7:])))
    return PlanarParameters(I=float(D[j, j]), mgl=float(-K[j, j]), l_F=float(abs(gen[j])), g=P.g,
                            source=f"full model at the balanced posture (3.22), robot locked, joint {j + 1}")


def planar_model(pp: PlanarParameters, accel_max: float, travel_m: float | None = None) -> Model:
    """q = [x (base), theta], u = a = x'' with |a| <= accel_max; linearized about upright:
    theta'' = omega^2 (theta - a/g) + (l_F/I) F_x."""
    q, qd, qdd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2), ca.SX.sym("qdd", 2)
    a, F = ca.SX.sym("a", 1), ca.SX.sym("F", 2)
    w2 = pp.omega ** 2
    r = ca.vertcat(qdd[0] - a, qdd[1] - w2 * (q[1] - a / pp.g) - pp.l_F / pp.I * F[0])
    res = ca.Function("planar_residual", [q, qd, qdd, a, F], [r])
    travel = ca.Function("travel2", [q], [q[0] ** 2])
    inf2 = np.full(2, np.inf)
    return Model("planar", res, q_bounds=(-inf2, inf2), qd_bounds=(-inf2, inf2),
                 u_bounds=(np.array([-accel_max]), np.array([accel_max])), held=[0], upright=[1],
                 q_start=np.zeros(2), u_start=np.zeros(1), travel=travel, u_scale=np.array([accel_max]))


def planar_max_force(pp: PlanarParameters, accel_max: float, pulse_s: float = PULSE_S,
                     horizon_s: float = math.inf) -> float:
    """Closed form: the largest F of a ``pulse_s`` push (base held) from which |a| <= A brings
    the linearized pendulum back. During the pulse xi = theta + theta'/omega obeys xi' =
    omega xi + l_F F/(I omega), so xi(tau) = l_F F (e^{omega tau} - 1)/(I omega^2); afterwards
    xi' = omega (xi - a/g), which can be driven to 0 within the time T iff |xi(tau)| <=
    (A/g)(1 - e^{-omega T}) (the capture condition for T -> inf). Hence
    F_max = (A/g)(1 - e^{-omega T}) I omega^2 / (l_F (e^{omega tau} - 1))."""
    w = pp.omega
    reach = accel_max / pp.g * (1.0 - math.exp(-w * horizon_s) if math.isfinite(horizon_s) else 1.0)
    return reach * pp.I * w ** 2 / (pp.l_F * (math.exp(w * pulse_s) - 1.0))


# ------------------------------------------------------------------ collocation


def _phase(model: Model, Z, h, F2):
    """Constraints of one phase: residual at every node (force ``F2``, an MX [2] or a list of
    them per node) and the trapezoidal defects with step(s) ``h``."""
    nq = model.nq
    n = Z.shape[1]
    q, qd, qdd, u = Z[:nq, :], Z[nq:2 * nq, :], Z[2 * nq:3 * nq, :], Z[3 * nq:, :]
    Fm = ca.repmat(F2, 1, n)
    res = model.residual.map(n)(q, qd, qdd, u, Fm)
    dq = q[:, 1:] - q[:, :-1] - h / 2 * (qd[:, 1:] + qd[:, :-1])
    dqd = qd[:, 1:] - qd[:, :-1] - h / 2 * (qdd[:, 1:] + qdd[:, :-1])
    return [ca.vec(res), ca.vec(dq), ca.vec(dqd)]


def _node_bounds(model: Model, n: int):
    lb = np.zeros((model.nz, n))
    ub = np.zeros((model.nz, n))
    nq = model.nq
    lb[:nq], ub[:nq] = model.q_bounds[0][:, None], model.q_bounds[1][:, None]
    lb[nq:2 * nq], ub[nq:2 * nq] = model.qd_bounds[0][:, None], model.qd_bounds[1][:, None]
    lb[2 * nq:3 * nq], ub[2 * nq:3 * nq] = -np.inf, np.inf
    lb[3 * nq:], ub[3 * nq:] = model.u_bounds[0][:, None], model.u_bounds[1][:, None]
    return lb, ub


@dataclass
class RecoveryResult:
    """A solved recovery problem: the push ``force_n`` (N) for ``pulse_s``, the grid ``t``
    (from the end of the pulse) and node values (columns) of the recovery, the IPOPT
    statistics."""

    force_n: float
    pulse_s: float
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    F: np.ndarray  # [2, n] the force at every node
    stats: dict
    travel_max_m: float = float("nan")

    @property
    def impulse_ns(self) -> float:
        return self.force_n * self.pulse_s


def held_accelerations(model: Model) -> ca.Function:
    """(q_free, qd_free, F[2]) -> qdd_free: the free coordinates' accelerations while the
    ``held`` ones stay at ``q_start`` at rest (their rows of the residual solved for qdd)."""
    nq = model.nq
    free = [k for k in range(nq) if k not in model.held]
    qf, qdf, F = ca.SX.sym("qf", len(free)), ca.SX.sym("qdf", len(free)), ca.SX.sym("F", 2)
    qddf = ca.SX.sym("qddf", len(free))
    q, qd, qdd = [ca.SX(float(v)) for v in model.q_start], [ca.SX(0)] * nq, [ca.SX(0)] * nq
    for i, k in enumerate(free):
        q[k], qd[k], qdd[k] = qf[i], qdf[i], qddf[i]
    r = model.residual(ca.vertcat(*q), ca.vertcat(*qd), ca.vertcat(*qdd), ca.DM(model.u_start), F)
    r = ca.vertcat(*[r[k] for k in free])
    A = ca.jacobian(r, qddf)
    b = ca.substitute(r, qddf, ca.SX.zeros(len(free)))
    return ca.Function("held_qdd", [qf, qdf, F], [-ca.solve(A, b)])


def pushed_state_function(model: Model, pulse_s: float = PULSE_S, steps: int = PULSE_STEPS) -> ca.Function:
    """F[2] -> [q; qd] at the end of the pulse from the balanced rest state, the held
    coordinates at rest: ``steps`` RK4 steps."""
    nq = model.nq
    free = [k for k in range(nq) if k not in model.held]
    nf = len(free)
    acc = held_accelerations(model)
    x, F = ca.SX.sym("x", 2 * nf), ca.SX.sym("F", 2)
    f = lambda xx: ca.vertcat(xx[nf:], acc(xx[:nf], xx[nf:], F))  # noqa: E731
    h = pulse_s / steps
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    step = ca.Function("rk4", [x, F], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    Fm = ca.MX.sym("F", 2)
    xf = step.fold(steps)(ca.DM([model.q_start[k] for k in free] + [0.0] * nf), ca.repmat(Fm, 1, steps))
    q = [float(v) for v in model.q_start]
    qd = [0.0] * nq
    q = [ca.MX(v) for v in q]
    qd = [ca.MX(v) for v in qd]
    for i, k in enumerate(free):
        q[k], qd[k] = xf[i], xf[nf + i]
    return ca.Function("pushed_state", [Fm], [ca.vertcat(*q, *qd)])


class RecoveryOCP:
    """From the pushed state (the pulse ``F e`` of ``pulse_s`` on the balanced system, the
    model's ``held`` coordinates at rest, integrated by RK4 at 1 ms:
    :func:`pushed_state_function`) the recovery phase of ``n_rec`` intervals over
    ``horizon_s`` with free inputs within the bounds, ending upright and at rest; optional
    travel bound (m); the pendulum within ``pendulum_max`` (rad) of upright throughout
    (``None``: unbounded). ``F`` is a decision variable (:meth:`maximize`) or fixed
    (:meth:`recover`)."""

    def __init__(self, model: Model, direction=(1.0, 0.0), *, pulse_s: float = PULSE_S, horizon_s: float = 1.5,
                 n_rec: int = 60, travel_m: float | None = None, effort_weight: float = 1e-6,
                 pendulum_max: float | None = PENDULUM_MAX, pulse_steps: int = PULSE_STEPS):
        if travel_m is not None and model.travel is None:
            raise ValueError(f"{model.name}: the model has no travel function")
        self.model, self.pulse_s, self.horizon_s = model, pulse_s, horizon_s
        self.n_rec, self.travel_m, self.pendulum_max = n_rec, travel_m, pendulum_max
        self.direction = np.asarray(direction, float)
        nz, nq = model.nz, model.nq
        n2 = n_rec + 1
        self.t = pulse_s + np.linspace(0, horizon_s, n2)
        x = ca.MX.sym("x", nz * n2 + 1)
        Z2 = ca.reshape(x[:nz * n2], nz, n2)
        Fs = x[-1]
        self.pushed = pushed_state_function(model, pulse_s, pulse_steps)
        g = _phase(model, Z2, horizon_s / n_rec, ca.DM.zeros(2))
        g.append(Z2[:2 * nq, 0] - self.pushed(Fs * ca.DM(self.direction)))  # starts at the pushed state
        lbg = [0.0] * int(sum(gi.numel() for gi in g))
        ubg = list(lbg)
        if travel_m is not None:
            g.append(ca.vec(model.travel.map(n2)(Z2[:nq, :])))
            lbg += [-np.inf] * n2
            ubg += [travel_m ** 2] * n2
        us = model.u_scale if model.u_scale is not None else np.ones(model.nu)
        effort = ca.sumsqr(Z2[3 * nq:, :] / ca.DM(us) - ca.DM(model.u_start / us)) * (horizon_s / n_rec)
        self._effort_weight, self._effort = effort_weight, effort
        self._x, self._F, self._g = x, Fs, ca.vertcat(*g)
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        lb2, ub2 = _node_bounds(model, n2)
        for k in model.upright:
            lb2[k, -1] = ub2[k, -1] = 0.0
            if pendulum_max is not None:  # a catch, not a new swing-up
                lb2[k, :-1], ub2[k, :-1] = -pendulum_max, pendulum_max
        lb2[nq:3 * nq, -1] = ub2[nq:3 * nq, -1] = 0.0  # at rest, no acceleration
        self.lbx0 = np.r_[lb2.T.ravel(), 0.0]
        self.ubx0 = np.r_[ub2.T.ravel(), np.inf]
        self.n2 = n2
        self.nlp_options = dict(NLP_OPTIONS) if model.name == "robot" else {}
        self._solvers: dict[str, ca.Function] = {}

    def _solver(self, mode: str, verbose: bool, ipopt: dict | None) -> ca.Function:
        if mode not in self._solvers:
            f = -self._F + self._effort_weight * self._effort if mode == "max" else self._effort
            opts = dict(LIMIT_IPOPT)
            opts.update(ipopt or {})
            nlp = {"x": self._x, "f": f, "g": self._g}
            self._solvers[mode] = ca.nlpsol(f"recovery_{mode}", "ipopt", nlp,
                                            ipopt_options(verbose, opts, **self.nlp_options))
        return self._solvers[mode]

    def initial_guess(self, force: float = 0.0) -> np.ndarray:
        m = self.model
        z = np.r_[m.q_start, np.zeros(2 * m.nq), m.u_start]
        return np.r_[np.tile(z, self.n2), force]

    def _result(self, res) -> RecoveryResult:
        m, nz, nq = self.model, self.model.nz, self.model.nq
        x = res.x
        Z = np.asarray(x[:-1]).reshape(self.n2, nz).T
        Fn = float(x[-1])
        travel = float("nan")
        if m.travel is not None:
            travel = float(np.sqrt(np.max(np.array(m.travel.map(self.n2)(Z[:nq])))))
        return RecoveryResult(force_n=Fn, pulse_s=self.pulse_s, t=self.t.copy(), q=Z[:nq], qd=Z[nq:2 * nq],
                              qdd=Z[2 * nq:3 * nq], u=Z[3 * nq:], F=np.zeros((2, self.n2)),
                              stats=res.stats.as_dict(), travel_max_m=travel)

    def maximize(self, x0=None, verbose: bool = False, ipopt: dict | None = None) -> RecoveryResult:
        """The largest force with a recovery (F a variable); raises SolverFailure."""
        solver = self._solver("max", verbose, ipopt)
        x0 = self.initial_guess(0.0) if x0 is None else x0
        res = solve_ipopt("recovery max", solver, self.n2, x0, self.lbx0, self.ubx0, self.lbg, self.ubg,
                          verbose=verbose)
        return self._result(res)

    def recover(self, force: float, x0=None, verbose: bool = False, ipopt: dict | None = None) -> RecoveryResult:
        """A least-effort recovery from the push ``force`` (N); raises SolverFailure if IPOPT
        finds none (infeasible or not converged)."""
        solver = self._solver("fixed", verbose, ipopt)
        lbx, ubx = self.lbx0.copy(), self.ubx0.copy()
        lbx[-1] = ubx[-1] = force
        x0 = self.initial_guess(force) if x0 is None else np.r_[np.asarray(x0)[:-1], force]
        res = solve_ipopt("recovery fixed", solver, self.n2, x0, lbx, ubx, self.lbg, self.ubg, verbose=verbose)
        return self._result(res)


def pack(res: RecoveryResult) -> np.ndarray:
    """Decision vector of a result (a warm start for the same grid)."""
    return np.r_[np.vstack([res.q, res.qd, res.qdd, res.u]).T.ravel(), res.force_n]


def bisect_impulse(ocp: RecoveryOCP, lo: float, hi: float, rel_tol: float = 0.01, max_steps: int = 12,
                   progress=None) -> dict:
    """Bisection on the force between a recoverable ``lo`` and an unrecoverable ``hi`` (N):
    recoverable = IPOPT solves :meth:`RecoveryOCP.recover`. Returns the bracket and the log."""
    log = []
    warm = None
    for _ in range(max_steps):
        if hi - lo <= rel_tol * hi:
            break
        mid = 0.5 * (lo + hi)
        try:
            r = ocp.recover(mid, x0=warm)
            ok, status, warm = True, r.stats["status"], pack(r)
        except SolverFailure as e:
            ok, status = False, e.status
        log.append({"force_n": mid, "recoverable": ok, "status": status})
        if progress:
            progress(f"  F = {mid:.4f} N: {'recoverable' if ok else 'not recoverable'} ({status})")
        lo, hi = (mid, hi) if ok else (lo, mid)
    return {"lo_n": lo, "hi_n": hi, "steps": log}


# ------------------------------------------------------------------ shortest swing-up


@dataclass
class MinTimeResult:
    """The time-optimal swing-up on ``n`` nodes: ``t1`` (s) and the node values."""

    t1: float
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    stats: dict
    lam_t1: float = float("nan")  # multiplier of the t1 bound (0 when t1 is interior)
    limit_ratios: dict = field(default_factory=dict)


class MinTimeSwingUp:
    """min t1 (plus ``effort_weight`` times the normalized torque effort) subject to the
    swing-up problem of 3.3 on ``n`` equidistant nodes, h = t1 / (n - 1): start (3.26a),
    end (3.26b), Table A.1 bounds (3.28)-(3.29), the velocity and torque bounds scaled by
    ``limit_scale``. :meth:`feasible` poses the same constraints at a fixed final time (least
    effort). Optional (this project, issue 24 item 3, the smooth variant): ``accel_limit``
    (7 values, rad/s^2) bounds |qdd_i| of joints 1..7 at every node (9 values: also of the
    pendulum's angles 8, 9); ``qd_scale`` (7 factors)
    tightens the velocity bounds of joints 1..7 further, to ``limit_scale * qd_scale_i`` of
    Table A.1. Both default to no change."""

    def __init__(self, pset: ParameterSet | None = None, n: int = 80, effort_weight: float = 1e-4,
                 limit_scale: float = 1.0, accel_limit=None, qd_scale=None):
        from .ocp_full import boundary_states

        self.pset = pset = pset or load_parameter_set()
        self.model = m = robot_model(pset)
        self.n, self.limit_scale = n, limit_scale
        nz, nq = m.nz, m.nq
        x = ca.MX.sym("x", nz * n + 1)
        Z = ca.reshape(x[:-1], nz, n)
        t1 = x[-1]
        g = ca.vertcat(*_phase(m, Z, t1 / (n - 1), ca.DM.zeros(2)))
        us = m.u_scale
        effort = ca.sumsqr(Z[3 * nq:, :] / ca.DM(us)) * t1 / (n - 1)
        self._nlp = {"x": x, "g": g}
        self._t1, self._effort, self._w = t1, effort, effort_weight
        lb, ub = _node_bounds(m, n)
        for k in range(7):  # velocity and torque limits optionally tightened (angles: the start
            row = nq + k      # posture (3.22) uses 75 % of joint 2's range)
            lb[row], ub[row] = lb[row] * limit_scale, ub[row] * limit_scale
        lb[3 * nq:], ub[3 * nq:] = lb[3 * nq:] * limit_scale, ub[3 * nq:] * limit_scale
        if qd_scale is not None:
            qd_scale = np.asarray(qd_scale, float)
            if qd_scale.shape != (7,) or not np.all((qd_scale > 0) & (qd_scale <= 1)):
                raise ValueError(f"MinTimeSwingUp: qd_scale must be 7 factors in (0, 1], got {qd_scale}")
            lb[nq:nq + 7] *= qd_scale[:, None]
            ub[nq:nq + 7] *= qd_scale[:, None]
        if accel_limit is not None:
            accel_limit = np.asarray(accel_limit, float)
            if accel_limit.shape not in ((7,), (nq,)) or not np.all(accel_limit > 0):
                raise ValueError(f"MinTimeSwingUp: accel_limit must be 7 (joints 1..7) or {nq} (with the "
                                 f"pendulum's 8, 9) values > 0 rad/s^2, got {accel_limit}")
            k = accel_limit.size
            lb[2 * nq:2 * nq + k] = -accel_limit[:, None]
            ub[2 * nq:2 * nq + k] = accel_limit[:, None]
        xs, xe = boundary_states(pset)
        lb[:2 * nq, 0] = ub[:2 * nq, 0] = xs
        lb[:2 * nq, -1] = ub[:2 * nq, -1] = xe
        self.lbx = np.r_[lb.T.ravel(), 0.05]
        self.ubx = np.r_[ub.T.ravel(), 10.0]
        self.ng = int(g.numel())
        self._solvers: dict[str, ca.Function] = {}

    def guess(self, traj, t1: float | None = None) -> np.ndarray:
        """Decision vector from a swing-up trajectory (time-scaled to ``t1``)."""
        t1 = float(traj.t[-1]) if t1 is None else t1
        s = float(traj.t[-1]) / t1  # time scaling: q(t) -> q(s t)
        tn = np.linspace(0, traj.t[-1], self.n)
        f = lambda v: np.vstack([np.interp(tn, traj.t, row) for row in v])  # noqa: E731
        Z = np.vstack([f(traj.q), s * f(traj.qd), s * s * f(traj.qdd), f(traj.tau)])
        return np.r_[Z.T.ravel(), t1]

    def _solver(self, mode: str, verbose: bool, ipopt: dict | None):
        if mode not in self._solvers:
            f = self._t1 + self._w * self._effort if mode == "min" else self._effort
            opts = dict(LIMIT_IPOPT)
            opts.update(ipopt or {})
            self._solvers[mode] = ca.nlpsol(f"swingup_{mode}", "ipopt", dict(self._nlp, f=f),
                                            ipopt_options(verbose, opts, **NLP_OPTIONS))
        return self._solvers[mode]

    def _result(self, res) -> MinTimeResult:
        nz, nq = self.model.nz, self.model.nq
        Z = res.x[:-1].reshape(self.n, nz).T
        t1 = float(res.x[-1])
        q, qd, tau = Z[:nq], Z[nq:2 * nq], Z[3 * nq:]
        ratios = {"q": (np.abs(q[:7]).max(1) / self.pset.q_limit).tolist(),
                  "qd": (np.abs(qd[:7]).max(1) / self.pset.qd_limit).tolist(),
                  "tau": (np.abs(tau).max(1) / self.pset.tau_limit).tolist()}
        return MinTimeResult(t1=t1, t=np.linspace(0, t1, self.n), q=q, qd=qd, qdd=Z[2 * nq:3 * nq], tau=tau,
                             stats=res.stats.as_dict(), lam_t1=float(res.lam_x[-1]), limit_ratios=ratios)

    def solve(self, x0: np.ndarray, verbose: bool = False, ipopt: dict | None = None) -> MinTimeResult:
        """The time-optimal swing-up from the guess ``x0``; raises SolverFailure."""
        res = solve_ipopt(f"min-time N={self.n}", self._solver("min", verbose, ipopt), self.n, x0, self.lbx,
                          self.ubx, np.zeros(self.ng), np.zeros(self.ng), verbose=verbose)
        return self._result(res)

    def feasible(self, t1: float, x0: np.ndarray, verbose: bool = False, ipopt: dict | None = None) -> MinTimeResult:
        """The swing-up at the fixed final time ``t1`` (least effort); raises SolverFailure
        when IPOPT finds none."""
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        lbx[-1] = ubx[-1] = t1
        x0 = np.r_[np.asarray(x0)[:-1], t1]
        res = solve_ipopt(f"swing-up t1={t1:g}", self._solver("fixed", verbose, ipopt), self.n, x0, lbx, ubx,
                          np.zeros(self.ng), np.zeros(self.ng), verbose=verbose)
        return self._result(res)


def provenance(command: str, solver: str = "") -> dict:
    """Where and how a result was made."""
    import datetime

    return {"command": command, "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "machine": f"{platform.node()} {platform.machine()} {platform.processor() or ''}".strip()
            + f", python {platform.python_version()}",
            "solver": solver or f"CasADi {ca.__version__} IPOPT (MUMPS), exact Hessian"}


# ------------------------------------------------------------------ the whole computation


def _ratios(res: RecoveryResult, pset: ParameterSet) -> dict:
    return {"q": float(np.max(np.abs(res.q[:7]).max(1) / pset.q_limit)),
            "qd": float(np.max(np.abs(res.qd[:7]).max(1) / pset.qd_limit)),
            "tau": float(np.max(np.abs(res.u).max(1) / pset.tau_limit))}


def _push_limit(d: str, horizon_s: float, n_rec: int, travel_m: float | None) -> dict:
    """The largest push along ``d`` (one NLP), with the travel bound ``travel_m`` (or none)."""
    pset = load_parameter_set()
    ocp = RecoveryOCP(robot_model(pset), DIRECTIONS[d], horizon_s=horizon_s, n_rec=n_rec, travel_m=travel_m)
    t0 = time.perf_counter()
    r = ocp.maximize()
    return {"force_n": r.force_n, "tool_travel_max_m": r.travel_max_m,
            "pendulum_max_deg": float(np.degrees(np.abs(r.q[7:]).max())),
            "limit_ratio_max": _ratios(r, pset), "ipopt_status": r.stats["status"],
            "iterations": r.stats["iterations"], "seconds": time.perf_counter() - t0}


def compute_physical_limit(pset: ParameterSet | None = None, *, horizon_s: float = 1.0, n_rec: int = 30,
                           swingup_nodes=(30, 60), directions=tuple(DIRECTIONS), travel_m: float = TRAVEL_M,
                           planar_accel: float = 10.0, progress=None, command: str = "",
                           workers: int = 1) -> dict:
    """Every number of ``cosim/score/physical_limit.json`` (see docs/physical-limit.md)."""
    from .trajectory import load_trajectory

    pset = pset or load_parameter_set()
    say = progress or (lambda _m: None)
    out: dict = {"push_duration_s": PULSE_S, "push_impulse_ns": {}, "push_force_n": {},
                 "push_impulse_ns_no_travel_bound": {}, "push_force_n_no_travel_bound": {}, "details": {}}
    t_start = time.perf_counter()
    jobs = [(d, horizon_s, n_rec, tm) for d in directions for tm in (travel_m, None)]
    if workers > 1:
        import multiprocessing

        with multiprocessing.get_context("fork").Pool(min(workers, len(jobs))) as pool:
            results = pool.starmap(_push_limit, jobs)
    else:
        results = [_push_limit(*j) for j in jobs]
    for k, d in enumerate(directions):
        res = {"travel": results[2 * k], "no_travel": results[2 * k + 1]}
        out["details"][d] = res
        for key, suffix in (("travel", ""), ("no_travel", "_no_travel_bound")):
            out["push_force_n" + suffix][d] = round(res[key]["force_n"], 5)
            out["push_impulse_ns" + suffix][d] = round(res[key]["force_n"] * PULSE_S, 6)
            say(f"push {d}, {key.replace('_', ' ')}: F = {res[key]['force_n']:.4f} N "
                f"({res[key]['iterations']} iterations, {res[key]['seconds']:.0f} s)")
    planar = {}
    for d in directions:
        pp = planar_parameters(pset, d)
        pm = planar_model(pp, planar_accel)
        sign = DIRECTIONS[d][0] if abs(DIRECTIONS[d][0]) > 0 else DIRECTIONS[d][1]
        r_free = RecoveryOCP(pm, (1.0, 0.0), horizon_s=3.0, n_rec=150, pendulum_max=None).maximize()
        r_tr = RecoveryOCP(pm, (1.0, 0.0), horizon_s=3.0, n_rec=150, pendulum_max=None, travel_m=travel_m).maximize()
        planar[d] = {"closed_form_force_n": planar_max_force(pp, planar_accel), "ocp_force_n": r_free.force_n,
                     "ocp_force_n_travel": r_tr.force_n, "omega_rad_s": pp.omega, "I_kgm2": pp.I,
                     "mgl_nm": pp.mgl, "l_F_m": pp.l_F, "source": pp.source, "sign": sign}
        say(f"reduced model {d}: closed form {planar[d]['closed_form_force_n']:.4f} N, OCP "
            f"{r_free.force_n:.4f} N, with travel <= {travel_m} m {r_tr.force_n:.4f} N")
    shipped = load_trajectory()
    x0 = None
    sw = []
    for n in swingup_nodes:
        p = MinTimeSwingUp(pset, n=n)
        if x0 is None:
            x0 = p.guess(shipped)
        res = p.solve(x0)
        x0 = p_guess_from(res, MinTimeSwingUp, pset, swingup_nodes, n)
        sw.append({"nodes": n, "t1_s": res.t1, "ipopt_status": res.stats["status"],
                   "limit_ratio_max": {k: float(max(v)) for k, v in res.limit_ratios.items()}})
        say(f"shortest swing-up, N = {n}: t1 = {res.t1:.4f} s")
    out["min_swingup_time_s"] = round(sw[-1]["t1_s"], 4)
    out["shipped_swingup_time_s"] = float(shipped.t[-1])
    out["swingup_ratio_shipped_to_min"] = round(float(shipped.t[-1]) / sw[-1]["t1_s"], 3)
    out["swingup_solves"] = sw
    out["bounds"] = {
        "limits": "Table A.1: |q_i| <= q_max, |qd_i| <= qd_max, |tau_i| <= tau_max, joints 1..7 (every node)",
        "tool_travel_m": travel_m,
        "tool_travel_definition": "Euclidean distance |r - r0| of the tool attachment point from r0 = FK(q_r0), "
                                  "every node of the recovery (push_*); push_*_no_travel_bound: none",
        "pendulum_max_deg": math.degrees(PENDULUM_MAX),
        "pendulum_definition": "|q8|, |q9| <= 90 deg throughout: a catch, not a new swing-up",
        "pushed_state": "pulse of F along the direction at the rod end for push_duration_s on the balanced "
                        "system at r0 (3.22), robot joints held (qdd_r = 0), RK4 at 1 ms",
        "recovered": "upright (q8 = q9 = 0) and at rest (qd = qdd = 0) at the end of the horizon",
        "horizon_s": horizon_s, "recovery_nodes": n_rec + 1,
        "reduced_model": {"base_accel_max_m_s2": planar_accel, **planar},
    }
    out["provenance"] = provenance(command or "cosim limit")
    out["provenance"]["seconds"] = round(time.perf_counter() - t_start, 1)
    out["provenance"]["param_hash"] = pset.hash()
    return out


def p_guess_from(res: MinTimeResult, cls, pset, nodes, n_done: int):
    """The next refinement's guess from a min-time solution (None after the last)."""
    k = list(nodes).index(n_done)
    if k + 1 >= len(nodes):
        return None
    from .ik_guess import JointTrajectory

    nxt = cls(pset, n=nodes[k + 1])
    traj = JointTrajectory(t=res.t, q=res.q, qd=res.qd, qdd=res.qdd, tau=res.tau)
    return nxt.guess(traj)


def write_json(data: dict, path) -> None:
    """Write ``data`` to ``path`` (temporary name, then rename)."""
    import json
    from pathlib import Path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    tmp.replace(path)
