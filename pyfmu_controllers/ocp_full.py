"""Step 3 of the swing-up pipeline: the complete system with torque input (section 3.3).

Formulation (mathematically the problem (3.25) of the thesis, cheaper to differentiate):

- variables per node i: z^i = [q^i (9); qd^i (9); qdd^i (9); tau^i (7)] (34), so besides the
  thesis's y_s (3.24) the joint accelerations are variables too;
- trapezoidal collocation (3.11) of x_s' = [qd; qdd] on the equidistant grid (3.2):
  q^{i+1} - q^i = h/2 (qd^i + qd^{i+1}), qd^{i+1} - qd^i = h/2 (qdd^i + qdd^{i+1}) (linear);
- the equations of motion (2.42) as the constraint tau_full(q^i, qd^i, qdd^i) = [tau^i; 0; 0]
  at every node (recursive Newton-Euler), which is the same as qdd^i = f_s(x^i, tau^i) of
  (2.43) because the mass matrix is invertible;
- cost (3.5)-(3.6) on x_s and u_s = tau with the weights (3.30) and references (3.31)-(3.32):
  x_r = x_s(t1) (3.26b), u_r = g_s([q_r^0; q_eu]) (first 7 entries);
- bounds (3.28)-(3.29) from Table A.1 on q, qd, tau of joints 1..7; q8, q9, their velocities
  and all accelerations unbounded; the initial and final conditions (3.26) as fixed bounds.

The derivatives IPOPT needs are built per node, once, as SX functions (constraint residual,
its 9 x 34 Jacobian, the upper triangle of the Hessian of lambda^T residual plus the cost's
diagonal), evaluated over the nodes with ``Function.map`` (two threads) in CasADi's virtual
machine and assembled, without any copying, into the block-diagonal sparse Jacobian and
Lagrangian Hessian handed to IPOPT through its ``jac_g``/``hess_lag`` options; the
collocation constraints are a constant sparse matrix and the cost a diagonal quadratic form.
Against CasADi's own derivatives of the same MX graph this halves time and memory at
N = 2001. Compiling the node functions to C (gcc -O1) would make them 7x faster but takes
50 s and 1 GB to compile (the Hessian is 2 MB of C), more than the whole pipeline needs.

Two features of the optimum show at the 1 ms resolution: the torques step at t = 1.95 s,
where R_s jumps from I to 1e3 I (3.30b), to u_r (up to 4.2 N m in axes 1 and 4), and stay
there; and the first few milliseconds carry a short torque transient (the torques at t0 are
free, the system starts from rest).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from sip_physics import system
from sip_physics.parameters import ParameterSet

from .ik_guess import JointTrajectory
from .ocp_common import T1, StageStats, interpolate_columns, ipopt_options, solve_ipopt, time_grid, trapezoid_weights

NQ, NTAU = 9, 7
NZ = 3 * NQ + NTAU  # variables per node
N_COARSE, N_FINE = 80, 2001
Q_S = np.array([1, 1, 1, 1, 1, 1, 1, 0, 1e3, 1, 1, 1e2, 1e1, 5e1, 1e2, 1e1, 0, 1e3], dtype=float)  # (3.30a)
R_S_EARLY, R_S_LATE, T_R_SWITCH = 1.0, 1e3, 1.95  # (3.30b)
Q_UPRIGHT = np.array([0.0, 0.0])  # q_eu (2.24a)
Q_HANGING = np.array([np.pi, 0.0])  # q_el (2.24b)
MAP_THREADS = 2
# IPOPT for every step-3 solve: besides tol = 1e-8, the unscaled constraint violation (the
# dynamics residual in N m and the collocation defects) must fall below 1e-10
FULL_IPOPT = {"constr_viol_tol": 1e-10}
WARM_START_IPOPT = {"warm_start_init_point": "yes", "mu_init": 1e-6, "warm_start_bound_push": 1e-6,
                    "warm_start_mult_bound_push": 1e-6}


@dataclass
class FullSolution:
    """Solution of step 3 on ``traj.t`` with the multipliers (for warm starts) and statistics."""

    traj: JointTrajectory
    lam_g: np.ndarray
    lam_x: np.ndarray
    stats: StageStats


def boundary_states(pset: ParameterSet) -> tuple[np.ndarray, np.ndarray]:
    """x_s(t0) (3.26a) and x_s(t1) (3.26b), each [q (9); qd (9)]."""
    qr0 = pset.q0[:7]
    return np.r_[qr0, Q_HANGING, np.zeros(9)], np.r_[qr0, Q_UPRIGHT, np.zeros(9)]


def reference_torque(pset: ParameterSet) -> np.ndarray:
    """u_r,s of (3.32): the robot's share of g_s at the final posture [q_r^0; q_eu]."""
    q = ca.SX.sym("q", NQ)
    g = ca.Function("g", [q], [system.gravity_vector(q, pset.params)])
    return np.array(g(np.r_[pset.q0[:7], Q_UPRIGHT])).ravel()[:NTAU]


def input_weights(t: np.ndarray) -> np.ndarray:
    """Diagonal of R_s^i (3.30b) per node."""
    return np.where(t <= T_R_SWITCH + 1e-9, R_S_EARLY, R_S_LATE)


class NodeFunctions:
    """The per-node constraint r(z) = tau_full(q, qd, qdd) - [tau; 0; 0], its Jacobian and the
    upper triangle of hess_z(lambda^T r) + diag(w), as CasADi functions (built once)."""

    _cache: dict[str, "NodeFunctions"] = {}

    def __init__(self, pset: ParameterSet):
        z = ca.SX.sym("z", NZ)
        q, qd, qdd, tau = z[:NQ], z[NQ:2 * NQ], z[2 * NQ:3 * NQ], z[3 * NQ:]
        r = system.inverse_dynamics(q, qd, qdd, None, pset.params) - ca.vertcat(tau, 0, 0)
        lam = ca.SX.sym("lam", NQ)
        w = ca.SX.sym("w", NZ)
        H = ca.triu(ca.hessian(ca.dot(lam, r), z)[0]) + ca.diag(w)
        # CSE would shrink the Jacobian and Hessian by only 1-2 % (28.8k / 86.8k SX
        # instructions) at 1.3 s of build time, so it is used for the residual only
        self.residual = ca.Function("node_residual", [z], [r], ["z"], ["r"], {"cse": True})
        self.jacobian = ca.Function("node_jacobian", [z], [ca.jacobian(r, z)], ["z"], ["J"])
        self.hessian = ca.Function("node_hessian", [z, lam, w], [H], ["z", "lam", "w"], ["H"])

    @classmethod
    def get(cls, pset: ParameterSet) -> "NodeFunctions":
        key = pset.hash()
        if key not in cls._cache:
            cls._cache[key] = cls(pset)
        return cls._cache[key]


def _mapped(f: ca.Function, n: int) -> ca.Function:
    return f.map(n, "thread", MAP_THREADS) if n >= 4 * MAP_THREADS else f.map(n)


def collocation_matrix(t: np.ndarray) -> ca.DM:
    """Constant sparse A with A vec(Z) = trapezoidal defects of q (with qd) and qd (with qdd)."""
    n = t.size
    dt = np.diff(t)
    rows, cols, vals = [], [], []
    for i in range(n - 1):
        h2 = dt[i] / 2
        for k in range(2 * NQ):  # defect row: q_k (k < 9) or qd_{k-9}; its derivative is var k + 9
            row = 2 * NQ * i + k
            a, b = NZ * i, NZ * (i + 1)
            rows += [row, row, row, row]
            cols += [b + k, a + k, a + k + NQ, b + k + NQ]
            vals += [1.0, -1.0, -h2, -h2]
    sp = ca.Sparsity.triplet(2 * NQ * (n - 1), NZ * n, rows, cols)
    A = ca.DM(sp, 0)
    # Sparsity.triplet sorts the entries column-major; fill in that order
    order = np.lexsort((np.array(rows), np.array(cols)))
    A.nz[:] = list(np.array(vals)[order])
    return A


class FullOCP:
    """The NLP of step 3 on an equidistant grid of ``n`` nodes, ready to solve."""

    def __init__(self, pset: ParameterSet, n: int, t1: float = T1):
        t_build = time.perf_counter()
        self.pset, self.n = pset, n
        self.t = time_grid(n, t1)
        nf = NodeFunctions.get(pset)
        self.xs, self.xe = boundary_states(pset)
        self.u_ref = reference_torque(pset)

        # cost 0.5 sum Wd (x - c)^2: trapezoidal weights times diag(Q_s, 0 (qdd), R_s^i)
        w = trapezoid_weights(self.t)
        Wd = np.zeros((NZ, n))
        Wd[:2 * NQ] = Q_S[:, None] * w[None, :]
        Wd[3 * NQ:] = input_weights(self.t)[None, :] * w[None, :]
        c = np.zeros((NZ, n))
        c[:2 * NQ] = self.xe[:, None]
        c[3 * NQ:] = self.u_ref[:, None]
        self.Wd, self.c = Wd, c

        x = ca.MX.sym("x", NZ * n)
        Zm = ca.reshape(x, NZ, n)
        A = collocation_matrix(self.t)
        g_id = ca.vec(_mapped(nf.residual, n)(Zm))
        g = ca.vertcat(g_id, ca.mtimes(A, x))
        f = 0.5 * ca.dot(ca.DM(Wd.T.ravel()), (x - ca.DM(c.T.ravel())) ** 2)
        self.n_id, self.n_col = NQ * n, A.shape[0]

        sp_J = ca.diagcat(*[nf.jacobian.sparsity_out(0)] * n)
        J_id = ca.sparsity_cast(_mapped(nf.jacobian, n)(Zm), sp_J)
        p = ca.MX.sym("p", 0)
        jac_g = ca.Function("jac_g", [x, p], [g, ca.vertcat(J_id, A)], ["x", "p"], ["g", "jac_g_x"])

        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", g.numel())
        sp_H = ca.diagcat(*[nf.hessian.sparsity_out(0)] * n)
        Hm = _mapped(nf.hessian, n)(Zm, ca.reshape(lam_g[:self.n_id], NQ, n), lam_f * ca.DM(Wd))
        hess = ca.Function("hess_lag", [x, p, lam_f, lam_g], [ca.sparsity_cast(Hm, sp_H)],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        self.nlp = {"x": x, "f": f, "g": g}
        self.plugin = {"jac_g": jac_g, "hess_lag": hess}

        lb = np.full((NZ, n), -np.inf)
        ub = np.full((NZ, n), np.inf)
        ub[:7] = pset.q_limit[:, None]
        ub[NQ:NQ + 7] = pset.qd_limit[:, None]
        ub[3 * NQ:] = pset.tau_limit[:, None]
        lb[:] = -ub
        for col, xb in ((0, self.xs), (n - 1, self.xe)):  # (3.26)
            lb[:2 * NQ, col] = ub[:2 * NQ, col] = xb
        self.lbx, self.ubx = lb.T.ravel(), ub.T.ravel()
        self.build_seconds = time.perf_counter() - t_build

    @property
    def n_variables(self) -> int:
        return NZ * self.n

    def pack(self, traj: JointTrajectory) -> np.ndarray:
        """vec(Z) from a trajectory on this grid."""
        return np.vstack([traj.q, traj.qd, traj.qdd, traj.tau]).T.ravel()

    def unpack(self, x: np.ndarray) -> JointTrajectory:
        Z = np.asarray(x).reshape(self.n, NZ).T
        return JointTrajectory(t=self.t.copy(), q=Z[:NQ].copy(), qd=Z[NQ:2 * NQ].copy(),
                               qdd=Z[2 * NQ:3 * NQ].copy(), tau=Z[3 * NQ:].copy())

    def solve(self, guess: JointTrajectory, verbose: bool = False, ipopt: dict | None = None,
              lam_g0: np.ndarray | None = None, lam_x0: np.ndarray | None = None) -> FullSolution:
        """Solve from ``guess`` (interpolated onto this grid if needed); raises SolverFailure."""
        if guess.n != self.n or not np.allclose(guess.t, self.t):
            guess = resample(guess, self.t)
        t0 = time.perf_counter()
        opts = dict(FULL_IPOPT)
        opts.update(ipopt or {})
        solver = ca.nlpsol(f"full_{self.n}", "ipopt", self.nlp, ipopt_options(verbose, opts, **self.plugin))
        build = self.build_seconds + time.perf_counter() - t0
        warm = {}
        if lam_g0 is not None:
            warm["lam_g0"] = lam_g0
        if lam_x0 is not None:
            warm["lam_x0"] = lam_x0
        ng = self.n_id + self.n_col
        res = solve_ipopt(f"full N={self.n}", solver, self.n, self.pack(guess), self.lbx, self.ubx,
                          np.zeros(ng), np.zeros(ng), verbose=verbose, build_seconds=build, **warm)
        res.stats.stage = "full"
        return FullSolution(traj=self.unpack(res.x), lam_g=res.lam_g, lam_x=res.lam_x, stats=res.stats)


def warm_multipliers(coarse: FullSolution, t_new: np.ndarray) -> np.ndarray:
    """Constraint multipliers of ``coarse`` carried over to the grid ``t_new``.

    The inverse-dynamics multipliers of node i scale with its trapezoidal weight (they are a
    density times w_i), the collocation multipliers approximate the co-state and are
    interpolated as they are (at the interval midpoints).
    """
    tc = coarse.traj.t
    nc = tc.size
    lam_id = coarse.lam_g[:NQ * nc].reshape(nc, NQ).T / trapezoid_weights(tc)[None, :]
    lam_id = interpolate_columns(tc, lam_id, t_new) * trapezoid_weights(t_new)[None, :]
    lam_col = coarse.lam_g[NQ * nc:].reshape(nc - 1, 2 * NQ).T
    lam_col = interpolate_columns(0.5 * (tc[1:] + tc[:-1]), lam_col, 0.5 * (t_new[1:] + t_new[:-1]))
    return np.r_[lam_id.T.ravel(), lam_col.T.ravel()]


def refine(pset: ParameterSet, coarse: FullSolution, n: int, verbose: bool = False,
           ipopt: dict | None = None) -> FullSolution:
    """Solve step 3 on n nodes, warm-started from a solution on another grid: states, inputs
    and accelerations interpolated linearly, multipliers by :func:`warm_multipliers`, IPOPT
    started close to the central path (small barrier parameter)."""
    ocp = FullOCP(pset, n)
    opts = dict(WARM_START_IPOPT)
    opts.update(ipopt or {})
    return ocp.solve(coarse.traj, verbose=verbose, ipopt=opts, lam_g0=warm_multipliers(coarse, ocp.t))


def resample(traj: JointTrajectory, t_new: np.ndarray) -> JointTrajectory:
    """Linear interpolation of every signal onto ``t_new``."""
    f = lambda v: interpolate_columns(traj.t, v, t_new)  # noqa: E731
    return JointTrajectory(t=t_new.copy(), q=f(traj.q), qd=f(traj.qd), qdd=f(traj.qdd), tau=f(traj.tau))


def solve_full(pset: ParameterSet, guess: JointTrajectory, n: int = N_COARSE, verbose: bool = False,
               ipopt: dict | None = None) -> FullSolution:
    """Step 3 on n nodes from ``guess`` (any grid)."""
    return FullOCP(pset, n).solve(guess, verbose=verbose, ipopt=ipopt)
