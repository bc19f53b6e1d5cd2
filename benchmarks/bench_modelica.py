"""The Modelica build route (``cosim build --from modelica``) against the Python-built plants.

Prints one JSON object with, per plant, measured in this run:

- ``definition_s``: pymoca translation + BLT sorting + FMU names (``sip_plants.from_modelica``),
  against ``python_definition_s`` (``sip_plants.plants``) and their ratio;
- ``build_fmu_s``: C code generation, compile and packing of that definition
  (``fmu_build.fmu.build_fmu(force=True)``), against the Python-built definition's;
- ``ode_instructions``: ``n_instructions()`` of the CasADi function ``xdot(x, u, p)`` of both,
  and their ratio; ``jacobian_instructions`` the same for the Jacobian d(xdot; y)/d(x; u) the FMU
  compiles (Modelica: implicit function theorem on the torn block; Python: hand-derived, or
  AD where the definition has none); the FMU sizes;
- ``sorting``: the BLT figures (unknowns, blocks, torn blocks and their linear solve).

Usage: ``python benchmarks/bench_modelica.py [NAME ...]`` (default: the three plants).
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fmu_build.fmu import build_fmu  # noqa: E402
from sip_plants import from_modelica as fm  # noqa: E402
from sip_plants import plants  # noqa: E402

PYTHON = {"SphericalPendulumCartesian": plants.cartesian_plant, "SphericalPendulumRobot": plants.rigid_plant,
          "SphericalPendulumRobotElastic": plants.elastic_plant}


def ode_instructions(c) -> int:
    return ca.Function("ode", [c.x, c.u, c.p], [c.xdot]).n_instructions()


def jacobian_instructions(c) -> int:
    jac = c.jacobian if c.jacobian is not None else ca.jacobian(ca.vertcat(c.xdot, c.y), ca.vertcat(c.x, c.u))
    return ca.Function("jacobian", [c.x, c.u, c.p], [jac]).n_instructions()


def measure(name: str) -> dict:
    t0 = time.perf_counter()
    mo = fm.FACTORIES[name]()
    t1 = time.perf_counter()
    py = PYTHON[name]()
    t2 = time.perf_counter()
    out = {"definition_s": round(t1 - t0, 2), "python_definition_s": round(t2 - t1, 2)}
    with tempfile.TemporaryDirectory() as d:
        t3 = time.perf_counter()
        a = build_fmu(mo, Path(d) / "modelica", force=True)
        t4 = time.perf_counter()
        b = build_fmu(py, Path(d) / "python", force=True)
        t5 = time.perf_counter()
        out |= {"build_fmu_s": round(t4 - t3, 2), "python_build_fmu_s": round(t5 - t4, 2),
                "build_fmu_ratio": round((t4 - t3) / (t5 - t4), 2),
                "fmu_bytes": a.stat().st_size, "python_fmu_bytes": b.stat().st_size}
    n_mo, n_py = ode_instructions(mo), ode_instructions(py)
    j_mo, j_py = jacobian_instructions(mo), jacobian_instructions(py)
    out |= {"jacobian_instructions": j_mo, "python_jacobian_instructions": j_py,
            "jacobian_instructions_ratio": round(j_mo / j_py, 3)}
    out |= {"ode_instructions": n_mo, "python_ode_instructions": n_py, "ode_instructions_ratio": round(n_mo / n_py, 3),
            "sorting": next((s for s in mo.notes if s.startswith("BLT")), "")}
    return out


def main(argv: list[str]) -> int:
    names = argv or list(fm.FACTORIES)
    print(json.dumps({n: measure(n) for n in names}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
