"""The swing-up trajectory: the three-step pipeline of chapter 3 and its artifact file.

:func:`compute_trajectory` runs step 1 (:mod:`.ocp_cartesian`), step 2 (:mod:`.ik_guess`)
and step 3 (:mod:`.ocp_full`) at N = 80, then refines step 3 by solving it again, warm
started, on finer grids up to the 1 ms grid N = 2001 (80 -> 400 -> 2001): the final
trajectory is an optimum at that resolution, not an interpolation.

The artifact is a ``.npz`` file (``numpy.load`` reads it) written deterministically: fixed
member order, fixed zip timestamps and permissions, ``meta.json`` with sorted keys. The same
data give the same bytes. The committed artifact for the default parameter set is
``pyfmu_controllers/data/swingup_trajectory.npz``; :func:`ensure_trajectory` re-solves only
when a parameter set's hash (or the problem definition) differs from the artifact's.
Regenerate it (about 10 s, 0.4 GB) with::

    cosim trajectory --stage full --out pyfmu_controllers/data/swingup_trajectory.npz
"""

from __future__ import annotations

import io
import json
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from sip_physics.parameters import ParameterSet, load_parameter_set

from . import ik_guess, ocp_full
from .ocp_cartesian import N_DEFAULT as N_CARTESIAN, solve_cartesian
from .ocp_common import T1

DATA_DIR = Path(__file__).parent / "data"
DEFAULT_PATH = DATA_DIR / "swingup_trajectory.npz"
FORMAT = "sip-cosim swing-up trajectory"
FORMAT_VERSION = 1
# Bump when the optimal control problem changes (weights, formulation, grid): artifacts with
# another problem version are re-solved by ensure_trajectory.
PROBLEM_VERSION = 1
REFINE_FACTOR = 5
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_ARRAYS = ("t", "q", "qd", "qdd", "tau", "cartesian_t", "cartesian_x", "cartesian_u")


class TrajectoryFileError(ValueError):
    """A trajectory artifact is missing, malformed or of another format."""


@dataclass
class Trajectory:
    """The swing-up trajectory of the complete system on the grid ``t`` (s).

    ``q``, ``qd``, ``qdd`` (9 x N, rad, rad/s, rad/s^2), ``tau`` (7 x N, N m). ``stages`` holds
    the statistics of every solve (dicts of :class:`~.ocp_common.StageStats` plus the step-2
    record), ``param_hash`` the :meth:`ParameterSet.hash` the trajectory was computed for.
    ``cartesian_*`` is the step-1 solution (t, x_p 10 x 80, u_p 3 x 80).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    param_hash: str
    problem: dict
    stages: list = field(default_factory=list)
    cartesian_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cartesian_x: np.ndarray = field(default_factory=lambda: np.zeros((10, 0)))
    cartesian_u: np.ndarray = field(default_factory=lambda: np.zeros((3, 0)))

    @property
    def n(self) -> int:
        return int(self.t.size)

    @property
    def x(self) -> np.ndarray:
        """States x_s = [q; qd] (18 x N)."""
        return np.vstack([self.q, self.qd])

    def joint_trajectory(self) -> ik_guess.JointTrajectory:
        return ik_guess.JointTrajectory(t=self.t, q=self.q, qd=self.qd, qdd=self.qdd, tau=self.tau)

    def limit_ratios(self, pset: ParameterSet) -> dict[str, np.ndarray]:
        """max |value| / limit per axis 1..7 for ``q``, ``qd``, ``tau`` (Table A.1)."""
        return ik_guess.limit_ratios(self.joint_trajectory(), pset)

    def final_stage(self) -> dict:
        return [s for s in self.stages if s.get("stage") == "full"][-1]


def problem_definition(n: int = ocp_full.N_FINE) -> dict:
    """What besides the parameters determines the trajectory (compared by ensure_trajectory)."""
    return {"problem_version": PROBLEM_VERSION, "t1": T1, "nodes": int(n),
            "schedule": refinement_schedule(n),
            "formulation": "trapezoidal collocation of (q, qd) with qdd, inverse dynamics "
                           "tau_full(q, qd, qdd) = [tau; 0; 0] at every node, weights (3.30)"}


def refinement_schedule(n_final: int) -> list[int]:
    """Node counts of the step-3 solves: 80, then x5 while at most half of n_final, then
    n_final (80 -> 400 -> 2001)."""
    nodes = [min(ocp_full.N_COARSE, n_final)]
    while nodes[-1] * REFINE_FACTOR <= n_final / 2:
        nodes.append(nodes[-1] * REFINE_FACTOR)
    if nodes[-1] != n_final:
        nodes.append(n_final)
    return nodes


def compute_trajectory(pset: ParameterSet | None = None, n: int = ocp_full.N_FINE, verbose: bool = False,
                       ipopt: dict | None = None,
                       progress: Callable[[str], None] | None = None) -> Trajectory:
    """Steps 1-3 of chapter 3 up to ``n`` nodes; ``ipopt`` overrides IPOPT options of every
    solve. Raises :class:`~.ocp_common.SolverFailure` (with IPOPT's status) on failure."""
    pset = pset or load_parameter_set()
    say = progress or (lambda _msg: None)
    stages = []

    say(f"step 1: pendulum with Cartesian acceleration input, N = {N_CARTESIAN}")
    cart = solve_cartesian(pset, N_CARTESIAN, verbose=verbose, ipopt=ipopt)
    stages.append(cart.stats.as_dict())

    say("step 2: inverse kinematics and inverse dynamics of the Cartesian solution")
    t0 = time.perf_counter()
    guess = ik_guess.convert(cart, pset)
    ratios = ik_guess.limit_ratios(guess, pset)
    stages.append({"stage": "ik_guess", "n_nodes": guess.n, "seconds": time.perf_counter() - t0,
                   "limit_reserve": ik_guess.limit_reserve(guess, pset),
                   **{f"{k}_ratio_max": v.tolist() for k, v in ratios.items()}})

    sol = None
    for k, nodes in enumerate(refinement_schedule(n)):
        if k == 0:
            say(f"step 3: complete system with torque input, N = {nodes}, from the step-2 guess")
            sol = ocp_full.solve_full(pset, guess, nodes, verbose=verbose, ipopt=ipopt)
        else:
            say(f"step 3: refinement to N = {nodes}, warm-started from N = {sol.traj.n}")
            sol = ocp_full.refine(pset, sol, nodes, verbose=verbose, ipopt=ipopt)
        stages.append(sol.stats.as_dict())

    tr = sol.traj
    return Trajectory(t=tr.t, q=tr.q, qd=tr.qd, qdd=tr.qdd, tau=tr.tau, param_hash=pset.hash(),
                      problem=problem_definition(n), stages=stages, cartesian_t=cart.t,
                      cartesian_x=cart.x, cartesian_u=cart.u)


# --- artifact I/O ---------------------------------------------------------------------------

def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.ascontiguousarray(a, dtype="<f8"), allow_pickle=False)
    return buf.getvalue()


def write_deterministic_npz(path: str | Path, arrays: dict[str, np.ndarray], meta: dict) -> Path:
    """Write ``arrays`` (as ``NAME.npy``) and ``meta`` (as ``meta.json``) to a zip that
    ``numpy.load`` reads; identical inputs give identical bytes. Written to a temporary file
    and renamed, so a failure leaves no partial artifact."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    members = [("meta.json", json.dumps(meta, sort_keys=True, indent=1, allow_nan=True).encode())]
    members += [(f"{name}.npy", _npy_bytes(arrays[name])) for name in sorted(arrays)]
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w") as zf:
        for name, data in members:
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            info.create_system = 3
            zf.writestr(info, data, compresslevel=9)
    tmp.replace(path)
    return path


def save_trajectory(traj: Trajectory, path: str | Path = DEFAULT_PATH) -> Path:
    """Write the artifact (see the module docstring)."""
    meta = {"format": FORMAT, "format_version": FORMAT_VERSION, "param_hash": traj.param_hash,
            "problem": traj.problem, "stages": traj.stages,
            "units": {"t": "s", "q": "rad", "qd": "rad/s", "qdd": "rad/s2", "tau": "N.m",
                      "cartesian_x": "x_p = [q8, q9, qd8, qd9, r, rd] (rad, rad/s, m, m/s)",
                      "cartesian_u": "u_p = rdd (m/s2)"}}
    return write_deterministic_npz(path, {name: getattr(traj, name) for name in _ARRAYS}, meta)


def load_trajectory(path: str | Path | None = None) -> Trajectory:
    """Read an artifact (default: the committed one); raises :class:`TrajectoryFileError`."""
    path = Path(path) if path else DEFAULT_PATH
    try:
        with zipfile.ZipFile(path) as zf:
            meta = json.loads(zf.read("meta.json"))
            arrays = {name: np.lib.format.read_array(io.BytesIO(zf.read(f"{name}.npy")), allow_pickle=False)
                      for name in _ARRAYS}
    except (OSError, KeyError, zipfile.BadZipFile, ValueError) as e:
        raise TrajectoryFileError(f"{path}: not a readable trajectory artifact ({e})") from None
    if meta.get("format") != FORMAT or meta.get("format_version") != FORMAT_VERSION:
        raise TrajectoryFileError(f"{path}: format {meta.get('format')!r} version {meta.get('format_version')!r}, "
                                  f"expected {FORMAT!r} version {FORMAT_VERSION}")
    n = arrays["t"].size
    for name, rows in (("q", 9), ("qd", 9), ("qdd", 9), ("tau", 7)):
        if arrays[name].shape != (rows, n):
            raise TrajectoryFileError(f"{path}: {name} has shape {arrays[name].shape}, expected ({rows}, {n})")
        if not np.all(np.isfinite(arrays[name])):
            raise TrajectoryFileError(f"{path}: {name} contains NaN or Inf")
    return Trajectory(param_hash=meta["param_hash"], problem=meta["problem"], stages=meta["stages"], **arrays)


def ensure_trajectory(pset: ParameterSet | None = None, path: str | Path | None = None, n: int = ocp_full.N_FINE,
                      cache_dir: str | Path | None = None, verbose: bool = False) -> Trajectory:
    """The trajectory for ``pset``: the artifact at ``path`` (default: the committed one) when
    it was computed for the same parameter hash and problem, else a fresh solve. With
    ``cache_dir``, fresh solves are stored there (``swingup_<hash>.npz``) and reused."""
    pset = pset or load_parameter_set()
    want = (pset.hash(), problem_definition(n))
    candidates = [Path(path) if path else DEFAULT_PATH]
    if cache_dir is not None:
        candidates.append(Path(cache_dir) / f"swingup_{pset.hash()[:16]}_n{n}.npz")
    for p in candidates:
        if p.exists():
            try:
                tr = load_trajectory(p)
            except TrajectoryFileError:
                continue
            if (tr.param_hash, tr.problem) == want:
                return tr
    tr = compute_trajectory(pset, n, verbose=verbose)
    if cache_dir is not None:
        save_trajectory(tr, candidates[-1])
    return tr
