"""Parameter sets of the 9-DOF system, with provenance, numeric or symbolic.

A set is a TOML file in ``sip_physics/data`` (``default.toml``); every value carries its
source. Robot links 1-6 come from the public LWR 4+ URDF and are transformed here into the DH
frames of thesis Table 2.2. :class:`Params` holds values as nested Python lists of scalars,
so the same model code runs on floats (numerics, tests) and on CasADi SX (FMU parameters).
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from fmu_build.checks import POSITIVE, Check, PositiveDefinite, Range, conditions, nonnegative, positive

DATA_DIR = Path(__file__).parent / "data"
N_BODIES = 9
N_ROBOT = 7
INERTIA_ORDER = ("xx", "yy", "zz", "xy", "xz", "yz")

# Fixed transform from DH frame k (Table 2.2) to URDF link frame k, k = 1..6: a rotation about
# x (deg) and the URDF origin in DH-frame-k coordinates. DH frame 0 is the URDF base raised by
# 0.3105 m; q_urdf = q_dh on every joint (verified in tests/model/test_parameters.py).
URDF_TO_DH = {
    1: (-90.0, (0.0, -0.2085, 0.0)),
    2: (0.0, (0.0, 0.0, 0.0)),
    3: (90.0, (0.0, 0.2085, 0.0)),
    4: (0.0, (0.0, 0.0, 0.0)),
    5: (-90.0, (0.0, -0.1985, 0.0)),
    6: (0.0, (0.0, 0.0, 0.0)),
}
URDF_BASE_TO_DH0_Z = 0.102 + 0.2085


@dataclass
class Params:
    """Physical parameters; entries are floats or CasADi SX scalars.

    ``m[i]``, ``com[i]`` (3), ``inertia[i]`` (6, order xx yy zz xy xz yz, about the centre of
    mass, in DH frame i+1) for bodies i = 0..8 (thesis bodies 1..9).
    """

    g: object
    d: list
    m: list
    com: list
    inertia: list
    K: list
    B: list
    fv: list
    fc: list
    fc_eps: object

    def inertia_matrix(self, i: int):
        """Symmetric inertia tensor (2.15) of body index i (0-based) as a 3x3 nested list."""
        xx, yy, zz, xy, xz, yz = self.inertia[i]
        return [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]


# FMU names, units and descriptions of every parameter, in the flat order used by the FMUs.
def parameter_layout() -> list[tuple[str, str, str]]:
    """``(fmu_name, unit, description)`` for every entry of the flat parameter vector."""
    rows = [("g", "m/s2", "acceleration of gravity")]
    rows += [(f"d[{k}]", "m", f"link length d{k} (Table A.2)") for k in range(1, 6)]
    for i in range(1, N_BODIES + 1):
        rows.append((f"m[{i}]", "kg", f"mass of body {i}"))
        rows += [(f"com[{i},{k}]", "m", f"centre of mass of body {i}, {'xyz'[k-1]} in DH frame {i}")
                 for k in range(1, 4)]
        rows += [(f"I[{i},{k}]", "kg.m2", f"inertia I{INERTIA_ORDER[k-1]} of body {i} about its centre of mass, DH frame {i}")
                 for k in range(1, 7)]
    rows += [(f"K[{j}]", "N.m/rad", f"joint {j} stiffness (elastic plant, 4.26)") for j in range(1, 8)]
    rows += [(f"B[{j}]", "kg.m2", f"joint {j} reflected rotor inertia (elastic plant, 4.26)") for j in range(1, 8)]
    rows += [(f"fv[{j}]", "N.m.s/rad", f"viscous friction of joint {j}") for j in range(1, 10)]
    rows += [(f"fc[{j}]", "N.m", f"Coulomb friction of joint {j} (tanh-smoothed)") for j in range(1, 10)]
    rows.append(("fc_eps", "rad/s", "velocity scale of the tanh-smoothed Coulomb friction"))
    return rows


def flatten(P: Params) -> list:
    """The flat parameter vector in :func:`parameter_layout` order."""
    out = [P.g, *P.d]
    for i in range(N_BODIES):
        out += [P.m[i], *P.com[i], *P.inertia[i]]
    return out + [*P.K, *P.B, *P.fv, *P.fc, P.fc_eps]


def unflatten(v) -> Params:
    """Inverse of :func:`flatten`; ``v`` is a sequence or a CasADi column."""
    v = [v[k] for k in range(len(parameter_layout()))]
    it = iter(v)
    take = lambda n: [next(it) for _ in range(n)]  # noqa: E731
    g = next(it)
    d = take(5)
    m, com, inertia = [], [], []
    for _ in range(N_BODIES):
        m.append(next(it))
        com.append(take(3))
        inertia.append(take(6))
    return Params(g=g, d=d, m=m, com=com, inertia=inertia, K=take(7), B=take(7), fv=take(9), fc=take(9), fc_eps=next(it))


def symbolic() -> tuple[ca.SX, Params]:
    """A fresh SX parameter vector and the :class:`Params` view of it."""
    p = ca.SX.sym("p", len(parameter_layout()))
    return p, unflatten(ca.vertsplit(p))


def validity_conditions(P: Params) -> list[Check]:
    """The checks that make a parameter set physical (:mod:`fmu_build.checks`): ranges of the
    scalar parameters (which the FMUs also declare as min/max), positive definite inertia
    tensors and the triangle inequality of each body.

    Works on floats and on SX (the FMUs evaluate the same list at initialization).
    """
    conds: list[Check] = [positive(P.g, "g")]
    conds += [Range(expr=P.d[k], name=f"d[{k+1}]", lo=POSITIVE,
                    message=f"d[{k+1}] must be positive (a link length the kinematics needs)") for k in range(5)]
    for i in range(N_BODIES):
        n = i + 1
        xx, yy, zz, xy, xz, yz = P.inertia[i]
        conds.append(positive(P.m[i], f"m[{n}]"))
        conds.append(PositiveDefinite(name=f"the inertia tensor I[{n},1..6] of body {n}", matrix=P.inertia_matrix(i),
                                      minor_names=("Ixx", "Ixx Iyy - Ixy^2", "det I")))
        # Triangle inequality (a real mass distribution): Ixx + Iyy >= Izz etc., in any frame.
        conds.append(Check(xx + yy - zz, f"I[{n},1..6] violates the triangle inequality Ixx + Iyy >= Izz", strict=False))
        conds.append(Check(yy + zz - xx, f"I[{n},1..6] violates the triangle inequality Iyy + Izz >= Ixx", strict=False))
        conds.append(Check(zz + xx - yy, f"I[{n},1..6] violates the triangle inequality Izz + Ixx >= Iyy", strict=False))
    conds += [positive(P.K[j], f"K[{j+1}]") for j in range(N_ROBOT)]
    conds += [positive(P.B[j], f"B[{j+1}]") for j in range(N_ROBOT)]
    conds += [nonnegative(P.fv[j], f"fv[{j+1}]") for j in range(N_BODIES)]
    conds += [nonnegative(P.fc[j], f"fc[{j+1}]") for j in range(N_BODIES)]
    conds.append(positive(P.fc_eps, "fc_eps"))
    return conds


def check_params(P: Params) -> None:
    """Raise ``ValueError`` naming the first non-physical or non-finite parameter."""
    for (name, _, _), value in zip(parameter_layout(), flatten(P)):
        if not math.isfinite(float(value)):
            raise ValueError(f"parameter {name} = {value} is not finite")
    for expr, message in conditions(validity_conditions(P)):
        if not float(expr) > 0:
            raise ValueError(f"{message} (value = {float(expr):.6g})")


@dataclass
class ParameterSet:
    """A loaded, checked parameter set: values, limits, initial state and sources."""

    name: str
    params: Params
    q_limit: np.ndarray  # rad, joints 1..7 (Table A.1)
    qd_limit: np.ndarray  # rad/s
    tau_limit: np.ndarray  # N m
    q0: np.ndarray  # rad, joints 1..9
    qd0: np.ndarray  # rad/s
    sources: dict[str, str] = field(default_factory=dict)

    def flat(self) -> np.ndarray:
        return np.array(flatten(self.params), dtype=float)

    def fmu_start_values(self) -> dict[str, float]:
        """FMU parameter name -> default value."""
        return {name: float(v) for (name, _, _), v in zip(parameter_layout(), self.flat())}

    def hash(self) -> str:
        """SHA-256 of the physical values and initial state (what a trajectory depends on)."""
        payload = json.dumps({"p": self.flat().tolist(), "q0": self.q0.tolist(), "qd0": self.qd0.tolist(),
                              "limits": [self.q_limit.tolist(), self.qd_limit.tolist(), self.tau_limit.tolist()]},
                             sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()


def _rot_x(deg: float) -> np.ndarray:
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def inertia_to_matrix(v) -> np.ndarray:
    xx, yy, zz, xy, xz, yz = v
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], dtype=float)


def matrix_to_inertia(M: np.ndarray) -> list[float]:
    return [M[0, 0], M[1, 1], M[2, 2], M[0, 1], M[0, 2], M[1, 2]]


def urdf_link_to_dh(k: int, com_urdf, inertia_urdf) -> tuple[list[float], list[float]]:
    """Express URDF link k's centre of mass and inertia in DH frame k (k = 1..6)."""
    deg, offset = URDF_TO_DH[k]
    R = _rot_x(deg)
    com = R @ np.asarray(com_urdf, float) + np.asarray(offset)
    inertia = R @ inertia_to_matrix(inertia_urdf) @ R.T
    return com.tolist(), matrix_to_inertia(inertia)


def _value(entry, where: str, key: str):
    if not isinstance(entry, dict) or "value" not in entry or "source" not in entry:
        raise ValueError(f"{where}: key '{key}' must be a table with 'value' and 'source'")
    return entry["value"]


def _vector(entry, where: str, key: str, n: int) -> list[float]:
    v = _value(entry, where, key)
    if not isinstance(v, list) or len(v) != n:
        raise ValueError(f"{where}: key '{key}' must be a list of {n} numbers, got {v!r}")
    return [float(x) for x in v]


def load_parameter_set(path: str | Path | None = None) -> ParameterSet:
    """Load and check a parameter set (default: ``data/default.toml``)."""
    path = Path(path) if path else DATA_DIR / "default.toml"
    where = str(path)
    with open(path, "rb") as f:
        doc = tomllib.load(f)
    sources: dict[str, str] = {}

    def src(key, entry):
        sources[key] = entry["source"]

    g = float(_value(doc.get("g"), where, "g")); src("g", doc["g"])
    d = _vector(doc.get("d"), where, "d", 5); src("d", doc["d"])

    links = doc.get("robot_links")
    if not isinstance(links, dict) or "file" not in links:
        raise ValueError(f"{where}: key 'robot_links.file' must name the robot link data file")
    link_path = path.parent / links["file"]
    with open(link_path, "rb") as f:
        urdf = tomllib.load(f)
    m, com, inertia = [], [], []
    for k in range(1, 7):
        link = urdf.get("link", {}).get(str(k))
        if link is None:
            raise ValueError(f"{link_path}: missing table [link.{k}]")
        c, I = urdf_link_to_dh(k, link["com"], link["inertia"])
        m.append(float(link["mass"])); com.append(c); inertia.append(I)
        sources[f"body.{k}"] = f"{urdf['source']}, link_{k}, transformed to DH frame {k}"
    for k in (7, 8, 9):
        body = doc.get("body", {}).get(str(k))
        if body is None:
            raise ValueError(f"{where}: missing table [body.{k}]")
        bw = f"{where} [body.{k}]"
        m.append(float(_value(body.get("mass"), bw, "mass")))
        com.append(_vector(body.get("com"), bw, "com", 3))
        inertia.append(_vector(body.get("inertia"), bw, "inertia", 6))
        sources[f"body.{k}"] = "; ".join(body[key]["source"] for key in ("mass", "com", "inertia"))

    vec = {}
    for key, n in (("K", 7), ("B", 7), ("fv", 9), ("fc", 9), ("q0", 9), ("qd0", 9)):
        vec[key] = _vector(doc.get(key), where, key, n); src(key, doc[key])
    fc_eps = float(_value(doc.get("fc_eps"), where, "fc_eps")); src("fc_eps", doc["fc_eps"])
    lim = doc.get("limits", {})
    q_lim = np.radians(_vector(lim.get("q"), where, "limits.q", 7))
    qd_lim = np.radians(_vector(lim.get("qd"), where, "limits.qd", 7))
    tau_lim = np.array(_vector(lim.get("tau"), where, "limits.tau", 7))
    for key in ("q", "qd", "tau"):
        src(f"limits.{key}", lim[key])

    P = Params(g=g, d=d, m=m, com=com, inertia=inertia, K=vec["K"], B=vec["B"], fv=vec["fv"], fc=vec["fc"], fc_eps=fc_eps)
    try:
        check_params(P)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    return ParameterSet(name=str(doc.get("name", path.stem)), params=P, q_limit=q_lim, qd_limit=qd_lim,
                        tau_limit=tau_lim, q0=np.array(vec["q0"]), qd0=np.array(vec["qd0"]), sources=sources)
