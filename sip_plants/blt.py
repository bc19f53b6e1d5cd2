"""Block-lower-triangular (BLT) sorting of an equation system, as a Modelica tool does it.

``solve_blt(F, v, known, known_value)`` makes ``F(v, known) = 0`` explicit, ``v = g(known)``:

1. the incidence of the equations on the unknowns (``ca.jacobian_sparsity``) is matched
   (``scipy.sparse.csgraph.maximum_bipartite_matching``: every equation gets one unknown; none
   left means the system is structurally singular);
2. the equations are a directed graph (equation i needs the one that solves an unknown it holds);
   its strongly connected components (``connected_components(..., connection="strong")``) are
   the blocks, solved in topological order;
3. into each equation only the already-solved unknowns it holds are substituted, once, so the
   cost grows about linearly with the size of the system (the SX graph is shared, never copied);
4. a scalar block must be affine in its unknown, ``c v + r = 0``: ``v = -r / c``. ``c`` may
   depend on earlier unknowns but must not be zero at the test point (default parameters and a
   generic state): a structural entry that is numerically zero (``cos(pi/2) = 6e-17``) is refused;
5. a larger block must be linear in its unknowns. It is *torn*: tear unknowns (state
   derivatives first, then the unknown held by most open equations) are taken as known until
   every other unknown of the block follows from one equation with one open unknown; the left
   equations are the residuals, affine in the tears, ``A t + b = 0`` (for the robot: the 9 joint
   accelerations, ``A`` is the mass matrix up to order and sign, the torn unknowns are the
   recursive Newton-Euler pass). :func:`linear_solve` solves it by LDL^T where ``A`` is a
   permuted symmetric positive definite matrix at the test point, else by CasADi's symbolic QR;
   a singular ``A`` at the test point is refused. A block that is nonlinear in its own unknowns
   is refused with its equations and unknowns named.

:meth:`BltSolution.jacobian` differentiates the solution without differentiating through a
torn block's factorization: ``dt/dk = -A^-1 dr/dk`` with the block's own factors.

Only equations and unknowns as SX are needed: :mod:`sip_plants.from_modelica` feeds it
pymoca's DAE residual.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, maximum_bipartite_matching

PIVOT_MIN = 1e-9  # smallest |coefficient| at the test point a scalar solve divides by
COND_MAX = 1e12  # largest condition number of a torn block's matrix at the test point


class ModelicaError(RuntimeError):
    """pymoca failed, or the translated model is not what the build needs."""


@dataclass
class Block:
    equations: list[int]
    unknowns: list[int]
    tears: list[int] = field(default_factory=list)
    method: str = ""  # of a torn block's linear solve: "ldl" or "qr"
    residual: ca.SX | None = None  # torn block: residuals r(tears, known), affine in the tears
    tear_values: ca.SX | None = None  # their solution
    solve: object = None  # B -> A^-1 B with the block's factors


@dataclass
class BltSolution:
    values: list  # unknown index -> SX expression of the known symbols
    blocks: list[Block]  # in solution order

    torn_deps: list = field(default_factory=list)  # unknown -> indices (into blocks) of the torn blocks it needs
    known: ca.SX | None = None
    syms: list = field(default_factory=list)

    @property
    def largest(self) -> int:
        return max((len(b.unknowns) for b in self.blocks), default=0)

    def jacobian(self, rows: list[int], wrt: ca.SX) -> ca.SX | None:
        """d values[rows] / d wrt (``wrt``: entries of the known symbols), without
        differentiating through a torn block's factorization: a tear t of a block with residual
        r(t, known) = 0 has dt/dwrt = -A^-1 dr/dwrt (implicit function theorem, with the block's
        own factors), the rows that need no torn block are differentiated directly. None if a
        row needs a torn block other than as its tear, or a torn block needs another one (not
        implemented: chains of torn blocks)."""
        out = []
        cache: dict[int, ca.SX] = {}
        for k in rows:
            deps = self.torn_deps[k]
            if not deps:
                out.append(ca.jacobian(self.values[k], wrt))
                continue
            (b,) = deps if len(deps) == 1 else (None,)
            block = self.blocks[b] if b is not None else None
            if block is None or k not in block.tears:
                return None
            if b not in cache:
                T = ca.vertcat(*[self.syms[t] for t in block.tears])
                dr = ca.substitute(ca.jacobian(block.residual, wrt), T, block.tear_values)
                cache[b] = -block.solve(dr)
            out.append(cache[b][block.tears.index(k), :])
        return ca.vertcat(*out)


def linear_solve(A: ca.SX, rhs: ca.SX, A_num: np.ndarray):
    """``A x = rhs`` symbolically. If ``A`` is, up to the order of its columns and the signs of its
    rows, symmetric positive definite at the test point (a mass matrix: the torn residuals are the
    joint torque balances, the tears the joint accelerations), by the unrolled LDL^T factorization
    of sip_physics (as the Python plant solves D qdd = rhs, no pivoting needed); otherwise by
    CasADi's symbolic QR. The order: the assignment of rows to columns with the largest product
    of |entries| (``linear_sum_assignment``), which puts the diagonal of a permuted SPD matrix back
    on the diagonal. Returns (x, "ldl" or "qr", a function that solves ``A X = B`` for a matrix
    ``B`` with the same factors)."""
    from scipy.optimize import linear_sum_assignment

    from sip_physics.dynamics import ldl_factors, ldl_solve

    n = A_num.shape[0]
    with np.errstate(divide="ignore"):
        cost = -np.log(np.abs(A_num))
    cost[~np.isfinite(cost)] = 1e6  # a zero entry: never on the diagonal unless it must be
    _, cols = linear_sum_assignment(cost)
    signs = np.sign(np.diag(A_num[:, cols]))
    M_num = signs[:, None] * A_num[:, cols]
    scale = np.max(np.abs(M_num))
    spd = bool((signs != 0).all()) and np.max(np.abs(M_num - M_num.T)) <= 1e-10 * scale
    if spd:
        try:
            np.linalg.cholesky(M_num)
        except np.linalg.LinAlgError:
            spd = False
    if not spd:
        return ca.solve(A, rhs), "qr", lambda B: ca.solve(A, B)
    S = ca.diag(ca.DM(signs))
    L, Dg = ldl_factors(S @ A[:, [int(c) for c in cols]])
    perm = [int(c) for c in cols]

    def solve(B: ca.SX) -> ca.SX:
        """A X = B with the factors above (shared by every right-hand side)."""
        X = ldl_solve(L, Dg, S @ B)
        out = ca.SX(n, B.shape[1])
        for i in range(n):  # the unknowns back in the columns' order
            out[perm[i], :] = X[i, :]
        return out

    return solve(rhs), "ldl", solve


def _label(eq: ca.SX, k: int, width: int = 90) -> str:
    s = str(eq)
    return f"#{k}: {s if len(s) <= width else s[:width] + '...'} = 0"


def _incidence(equations: list, unknowns: ca.SX) -> list[list[int]]:
    sp = ca.jacobian_sparsity(ca.vertcat(*equations), unknowns)
    rows, cols = sp.get_triplet()
    inc: list[list[int]] = [[] for _ in equations]
    for r, c in zip(rows, cols):
        inc[r].append(c)
    return inc


def _blocks(inc: list[list[int]], n: int, unk_names: list[str], eq_labels) -> list[Block]:
    rows = [r for r, cs in enumerate(inc) for _ in cs]
    cols = [c for cs in inc for c in cs]
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    match = maximum_bipartite_matching(graph, perm_type="column")  # equation -> unknown
    if (match < 0).any():
        bad_eq = [int(r) for r in np.flatnonzero(match < 0)]
        matched = set(int(c) for c in match if c >= 0)
        bad_unk = [unk_names[c] for c in range(n) if c not in matched]
        raise ModelicaError("the equations are structurally singular: no unknown for "
                            f"{[eq_labels(r) for r in bad_eq[:5]]}; unknowns no equation determines: {bad_unk[:10]}")
    owner = np.empty(n, int)  # unknown -> equation that solves it
    owner[match] = np.arange(n)
    # edge i -> j: equation i holds the unknown equation j solves
    er = [r for r, cs in enumerate(inc) for c in cs if owner[c] != r]
    ec = [int(owner[c]) for r, cs in enumerate(inc) for c in cs if owner[c] != r]
    dep = csr_matrix((np.ones(len(er)), (er, ec)), shape=(n, n))
    n_comp, label = connected_components(dep, directed=True, connection="strong")
    members: list[list[int]] = [[] for _ in range(n_comp)]
    for r in range(n):
        members[label[r]].append(r)
    needs: list[set[int]] = [set() for _ in range(n_comp)]
    for i, j in zip(er, ec):
        if label[i] != label[j]:
            needs[label[i]].add(label[j])
    users: list[list[int]] = [[] for _ in range(n_comp)]
    for b, ns in enumerate(needs):
        for m in ns:
            users[m].append(b)
    open_needs = [len(ns) for ns in needs]
    ready = [(members[b][0], b) for b in range(n_comp) if open_needs[b] == 0]
    heapq.heapify(ready)
    order = []
    while ready:  # Kahn's topological sort, the lowest equation number first among the ready
        _, b = heapq.heappop(ready)
        order.append(b)
        for u in users[b]:
            open_needs[u] -= 1
            if open_needs[u] == 0:
                heapq.heappush(ready, (members[u][0], u))
    return [Block(members[b], [int(match[r]) for r in members[b]]) for b in order]


def solve_blt(equations, unknowns: ca.SX, known: ca.SX, known_value, *, unknown_names: list[str] | None = None,
              prefer_tear: set[int] | frozenset = frozenset()) -> BltSolution:
    """Solve ``equations(unknowns, known) = 0`` for ``unknowns`` (a column of SX symbols) by BLT
    sorting (module docstring). ``known_value`` (numbers for ``known``: default parameters and a
    generic state) is the test point at which pivots must be nonzero; ``prefer_tear`` are the
    indices of unknowns to tear first in an algebraic loop (the state derivatives)."""
    eqs = list(equations) if isinstance(equations, (list, tuple)) else list(ca.vertsplit(equations))
    n = unknowns.numel()
    syms = [unknowns[k] for k in range(n)]
    names = unknown_names or [s.name() for s in syms]
    if len(eqs) != n:
        raise ModelicaError(f"{len(eqs)} equations for {n} unknowns")
    known_value = np.asarray(known_value, float).ravel()

    def label(k):
        return _label(eqs[k], k)

    def at_test_point(expr: ca.SX) -> np.ndarray:
        return np.array(ca.Function("at", [known], [expr])(known_value), float)

    inc = _incidence(eqs, unknowns)
    blocks = _blocks(inc, n, names, label)
    sol: list = [None] * n

    def substituted(k: int, extra: dict[int, ca.SX] | None = None) -> ca.SX:
        """Equation k with the solved unknowns it holds replaced by their expressions."""
        idx = [c for c in inc[k] if sol[c] is not None or (extra and c in extra)]
        if not idx:
            return eqs[k]
        vals = [sol[c] if sol[c] is not None else extra[c] for c in idx]
        return ca.substitute([eqs[k]], [ca.vertcat(*[syms[c] for c in idx])], [ca.vertcat(*vals)])[0]

    def nonlinear(block: Block, why: str) -> ModelicaError:
        what = ("a scalar block" if len(block.unknowns) == 1 else f"a block of {len(block.unknowns)} equations")
        return ModelicaError(f"{what} is nonlinear in its own unknowns "
                             f"({why}); nonlinear blocks (Newton iteration, tearing) are not supported. Unknowns: "
                             f"{[names[c] for c in sorted(block.unknowns)]}; equations: "
                             f"{[label(r) for r in block.equations]}")

    def affine_solve(k: int, c: int, e: ca.SX, block: Block, open_syms: ca.SX) -> ca.SX | None:
        """``unknown c`` from equation ``e`` (= equation k substituted); None if its coefficient is
        zero at the test point."""
        coef = ca.jacobian(e, syms[c])
        if ca.depends_on(coef, open_syms):
            raise nonlinear(block, f"the coefficient of {names[c]} in equation {label(k)} depends on the block's unknowns")
        if abs(float(at_test_point(coef).item())) <= PIVOT_MIN:
            return None
        return -ca.substitute(e, syms[c], ca.SX(0)) / coef

    for block in blocks:
        if len(block.unknowns) == 1:
            k, c = block.equations[0], block.unknowns[0]
            v = affine_solve(k, c, substituted(k), block, syms[c])
            if v is None:
                raise ModelicaError(f"equation {label(k)} would define {names[c]}, but its coefficient is zero "
                                    "at the default parameters and the test state")
            sol[c] = v
            continue
        _solve_linear_block(block, eqs, syms, names, inc, sol, substituted, affine_solve, nonlinear,
                            at_test_point, prefer_tear, label)
    block_of = {c: b for b, blk in enumerate(blocks) for c in blk.unknowns}
    torn_deps: list = [None] * n
    for b, blk in enumerate(blocks):  # topological order: what a block needs is known already
        deps = {b} if blk.tears else set()
        for k in blk.equations:
            for c in inc[k]:
                if block_of[c] != b:
                    deps |= torn_deps[c]
        for c in blk.unknowns:
            torn_deps[c] = frozenset(deps)
    return BltSolution(values=sol, blocks=blocks, torn_deps=torn_deps, known=known, syms=syms)


def _solve_linear_block(block, eqs, syms, names, inc, sol, substituted, affine_solve, nonlinear, at_test_point,
                        prefer_tear, label):
    """Tear ``block`` (module docstring, 5.) and solve its residuals, affine in the tears."""
    U = set(block.unknowns)
    block_syms = ca.vertcat(*[syms[c] for c in block.unknowns])
    local: dict[int, ca.SX] = {}  # unknown -> expression in the tears (and the known symbols)
    tears: list[int] = []
    open_eq = set(block.equations)
    open_of = {k: {c for c in inc[k] if c in U} for k in block.equations}
    while len(local) < len(U):
        progress = True
        while progress:
            progress = False
            for k in sorted(open_eq):
                left = open_of[k] - local.keys()
                if len(left) != 1:
                    continue
                (c,) = left
                v = affine_solve(k, c, substituted(k, local), block, block_syms)
                if v is None:
                    continue  # a numerically zero pivot: the equation stays a residual
                local[c] = v
                open_eq.discard(k)
                progress = True
        if len(local) == len(U):
            break
        cand = [c for c in block.unknowns if c not in local]
        count = {c: sum(c in open_of[k] for k in open_eq) for c in cand}
        t = max(cand, key=lambda c: (c in prefer_tear, count[c], -c))
        tears.append(t)
        local[t] = syms[t]
    block.tears = tears
    res_eq = sorted(open_eq)
    if len(res_eq) != len(tears):  # cannot happen: as many equations as unknowns per block
        raise ModelicaError(f"tearing left {len(res_eq)} residuals for {len(tears)} tears")
    if tears:
        T = ca.vertcat(*[syms[t] for t in tears])
        r = ca.vertcat(*[substituted(k, local) for k in res_eq])
        A = ca.jacobian(r, T)
        if ca.depends_on(A, block_syms):
            raise nonlinear(block, "the torn residuals are not affine in the tear unknowns "
                            f"{[names[t] for t in tears]}")
        b = ca.substitute(r, T, ca.SX.zeros(T.shape))
        A_num = at_test_point(A)
        if not np.isfinite(A_num).all() or np.linalg.cond(A_num) > COND_MAX:
            raise ModelicaError(f"the linear block of {[names[c] for c in block.unknowns]} is singular at the "
                                f"default parameters and the test state (tears {[names[t] for t in tears]}, "
                                f"residual equations {[label(k) for k in res_eq]})")
        t_sol, block.method, block.solve = linear_solve(A, -b, A_num)
        block.residual, block.tear_values = r, t_sol
        others = [c for c in block.unknowns if c not in tears]
        vals = ca.substitute([ca.vertcat(*[local[c] for c in others])], [T], [t_sol])[0] if others else None
        for i, t in enumerate(tears):
            sol[t] = t_sol[i]
        for i, c in enumerate(others):
            sol[c] = vals[i]
    else:
        for c in block.unknowns:
            sol[c] = local[c]
