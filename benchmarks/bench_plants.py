"""Plant FMU benchmark (issue 3): prints one JSON object.

- time to build all plant FMUs from scratch;
- microseconds per fmi2GetDerivatives / fmi2GetDirectionalDerivative / 1 ms fmi2DoStep of each
  plant, timed in C (benchmarks/fmu_calls.c, no Python in the loop), and per whole Jacobian
  d xdot / d(x, u) requested seed by seed (one call per unit seed after each state change, as
  CVODE-type importers build it);
- pinocchio::aba and pinocchio::computeABADerivatives on the same 9-DOF model, timed in C++
  (benchmarks/pinocchio_aba.cpp) in the same run, and the ratios. Also both timed through
  Python calls, for reference.

Usage: python benchmarks/bench_plants.py [--no-pinocchio-cxx]
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "model"))

from fmpy import extract, read_model_description  # noqa: E402

from fmu_catalog.build import build_all  # noqa: E402
from sip_plants.plants import PLANTS  # noqa: E402

WORK = ROOT / "build" / "bench"


def _compile_harness() -> Path:
    exe = WORK / "fmu_calls"
    src = ROOT / "benchmarks" / "fmu_calls.c"
    if not exe.exists() or exe.stat().st_mtime < src.stat().st_mtime:
        subprocess.run(["gcc", "-O2", "-o", str(exe), str(src), "-I", str(ROOT / "fmu_build" / "runtime"), "-ldl"], check=True)
    return exe


def _time_fmu(exe: Path, fmu: Path) -> dict:
    md = read_model_description(str(fmu))
    d = Path(extract(str(fmu)))
    try:
        ders = [dv.variable for dv in md.derivatives]
        state_vars = [dv.variable.derivative for dv in md.derivatives]
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        vr_file = d / "vrs.txt"
        vr_file.write_text(f"{len(ders)} {len(inputs)}\n"
                           + " ".join(str(v.valueReference) for v in state_vars) + "\n"
                           + " ".join(str(v.valueReference) for v in ders) + "\n"
                           + " ".join(str(v.valueReference) for v in inputs) + "\n")
        lib = d / "binaries" / "linux64" / f"{md.modelExchange.modelIdentifier}.so"
        out = subprocess.run([str(exe), str(lib), md.guid, (d / "resources").as_uri(), str(vr_file)],
                             capture_output=True, text=True, check=True).stdout
        return json.loads(out)
    finally:
        shutil.rmtree(d, ignore_errors=True)


def _pinocchio_cxx(model_bin: Path) -> tuple[float, float]:
    """Microseconds per pinocchio::aba and per pinocchio::computeABADerivatives."""
    import cmeel  # noqa: F401  (pin's installation prefix)
    prefix = Path(sys.modules["cmeel"].__file__).parent.parent / "cmeel.prefix"
    import casadi
    eigen = Path(casadi.__file__).parent / "include" / "eigen3"
    exe = WORK / "pinocchio_aba"
    src = ROOT / "benchmarks" / "pinocchio_aba.cpp"
    if not exe.exists() or exe.stat().st_mtime < src.stat().st_mtime:
        print("compiling the Pinocchio harness (about 90 s, once)...", file=sys.stderr)
        subprocess.run(["g++", "-O2", "-DNDEBUG", "-std=c++17", "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
                        "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
                        f"-I{prefix / 'include'}", f"-I{eigen}", str(src), "-o", str(exe),
                        f"-L{prefix / 'lib'}", "-lpinocchio_default", "-lboost_serialization",
                        f"-Wl,-rpath,{prefix / 'lib'}"], check=True)
    out = subprocess.run([str(exe), str(model_bin)], capture_output=True, text=True, check=True).stdout
    return float(out.split()[0]), float(out.split()[1])


def _python_level(fmu: Path, model) -> dict:
    """Both through Python calls (ctypes for the FMU, the bindings for Pinocchio)."""
    import ctypes

    import pinocchio as pin
    from fmpy.fmi2 import FMU2Model

    md = read_model_description(str(fmu))
    d = extract(str(fmu))
    m = FMU2Model(guid=md.guid, unzipDirectory=d, modelIdentifier=md.modelExchange.modelIdentifier, instanceName="py")
    m.instantiate(); m.setupExperiment(startTime=0); m.enterInitializationMode(); m.exitInitializationMode()
    m.enterContinuousTimeMode()
    n = len(md.derivatives)
    x = (ctypes.c_double * n)(*([0.3] * n))
    dx = (ctypes.c_double * n)()
    N = 20000
    t0 = time.perf_counter()
    for _ in range(N):
        m.fmi2SetContinuousStates(m.component, x, n)
        m.fmi2GetDerivatives(m.component, dx, n)
    t_fmu = (time.perf_counter() - t0) / N * 1e6
    m.terminate(); m.freeInstance(); shutil.rmtree(d, ignore_errors=True)
    data = model.createData()
    q, v, tau = np.full(9, 0.3), np.full(9, 0.3), np.ones(9)
    t0 = time.perf_counter()
    for _ in range(N):
        pin.aba(model, data, q, v, tau)
    t_pin = (time.perf_counter() - t0) / N * 1e6
    return {"fmu_derivatives_us": round(t_fmu, 3), "pinocchio_aba_us": round(t_pin, 3), "ratio": round(t_fmu / t_pin, 3)}


def main() -> None:
    WORK.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        paths = build_all(Path(tmp), force=True, names=list(PLANTS))
        t_build = time.perf_counter() - t0
        fmus = {p.stem: WORK / p.name for p in paths}
        for p in paths:
            shutil.copy(p, fmus[p.stem])
    exe = _compile_harness()
    per_plant = {name: _time_fmu(exe, path) for name, path in fmus.items()}
    from pinocchio_reference import build as build_pinocchio

    model, _ = build_pinocchio()
    model_bin = WORK / "sip_9dof.bin"
    model.saveToBinary(str(model_bin))
    result = {"build_all_plants_s": round(t_build, 1), "plants": per_plant}
    rigid = per_plant["SphericalPendulumRobot"]
    if "--no-pinocchio-cxx" not in sys.argv:
        t_aba, t_aba_der = _pinocchio_cxx(model_bin)
        result["pinocchio_aba_cxx_us"] = round(t_aba, 4)
        result["pinocchio_aba_derivatives_cxx_us"] = round(t_aba_der, 4)
        result["ratio_derivatives_vs_aba"] = round(rigid["derivatives_us"] / t_aba, 3)
        result["ratio_jacobian_vs_aba_derivatives"] = round(rigid["jacobian_seed_by_seed_us"] / t_aba_der, 3)
        result["pinocchio_aba_derivatives_over_aba"] = round(t_aba_der / t_aba, 3)
    # one directional derivative right after a state change (so it includes the Jacobian)
    result["directional_over_derivatives"] = round(rigid["directional_derivative_us"] / rigid["derivatives_us"], 3)
    result["jacobian_seed_by_seed_over_derivatives"] = round(
        rigid["jacobian_seed_by_seed_us"] / rigid["derivatives_us"], 3)
    result["python_level"] = _python_level(fmus["SphericalPendulumRobot"], model)
    result["goals"] = {"ratio_derivatives_vs_aba": "<= 1.0", "jacobian_seed_by_seed_over_derivatives": "<= 6",
                       "build_all_plants_s": "< 120"}
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
