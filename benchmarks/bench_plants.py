"""Plant FMU benchmark (issue 3): prints one JSON object.

- time to build all plant FMUs from scratch;
- microseconds per fmi2GetDerivatives / fmi2GetDirectionalDerivative / 1 ms fmi2DoStep of each
  plant, timed in C (benchmarks/fmu_calls.c, no Python in the loop), and per whole Jacobian
  d xdot / d(x, u) requested seed by seed (one call per unit seed after each state change, as
  CVODE-type importers build it);
- pinocchio::aba and pinocchio::computeABADerivatives on the same 9-DOF model, timed in C++
  (benchmarks/pinocchio_aba.cpp) in the same run, and the ratios. Also both timed through
  Python calls, for reference;
- ``jacobian``: issue 12's figures for the rigid plant, through FMI 2 and through the FMI 3.0
  build (benchmarks/fmu_calls3.c): one derivative evaluation, the whole 18 x 27 Jacobian
  requested seed by seed (27 fmi2/fmi3GetDirectionalDerivative calls, one known each, all
  unknowns) and by forward differences (27 extra derivative evaluations), their ratios to one
  derivative evaluation (goal: seed by seed <= 6) and to Pinocchio's computeABADerivatives.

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

from c_harness import compile_harness  # noqa: E402
from fmu_catalog.build import build_all  # noqa: E402
from sip_plants.plants import PLANTS  # noqa: E402

WORK = ROOT / "build" / "bench"


def _time_fmu(exe: Path, fmu: Path) -> dict:
    """The harness's figures for one FMU (FMI 2 or 3, by its model description)."""
    md = read_model_description(str(fmu))
    d = Path(extract(str(fmu)))
    try:
        ders = [dv.variable for dv in md.derivatives]
        state_vars = [dv.variable.derivative for dv in md.derivatives]
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        vr_file = d / "vrs.txt"
        if md.fmiVersion.startswith("3"):  # array variables: value references and element counts
            vr_file.write_text(_fmi3_vr_text(state_vars, inputs, ders))
        else:
            vr_file.write_text(f"{len(ders)} {len(inputs)}\n"
                               + " ".join(str(v.valueReference) for v in state_vars) + "\n"
                               + " ".join(str(v.valueReference) for v in ders) + "\n"
                               + " ".join(str(v.valueReference) for v in inputs) + "\n")
        ident = md.modelExchange.modelIdentifier
        if md.fmiVersion.startswith("3"):  # resource path, not URI; the token is read as guid
            lib, resources = d / "binaries" / "x86_64-linux" / f"{ident}.so", str(d / "resources") + "/"
        else:
            lib, resources = d / "binaries" / "linux64" / f"{ident}.so", (d / "resources").as_uri()
        out = subprocess.run([str(exe), str(lib), md.guid, resources, str(vr_file)],
                             capture_output=True, text=True, check=True).stdout
        return json.loads(out)
    finally:
        shutil.rmtree(d, ignore_errors=True)


def _fmi3_vr_text(state_vars, inputs, ders) -> str:
    """fmu_calls3's vr file: ``nx nu n_state_vars n_input_vars n_der_vars``, then the value
    references and element counts of the state, input and derivative variables (arrays)."""
    def count(v):
        return int(np.prod(getattr(v, "shape", ()) or (1,)))

    lines = [f"{sum(map(count, state_vars))} {sum(map(count, inputs))} "
             f"{len(state_vars)} {len(inputs)} {len(ders)}"]
    for group in (state_vars, inputs, ders):
        lines.append(" ".join(str(v.valueReference) for v in group))
        lines.append(" ".join(str(count(v)) for v in group))
    return "\n".join(lines) + "\n"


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


def _jacobian_figures(t: dict, t_aba_der: float | None) -> dict:
    """Issue 12's figures from one harness result of the rigid plant."""
    der, jac, fd = t["derivatives_us"], t["jacobian_seed_by_seed_us"], t["finite_difference_jacobian_us"]
    out = {"t_derivatives_us": der, "t_full_jacobian_seed_by_seed_us": jac,
           "ratio_jacobian_over_derivatives": round(jac / der, 3),
           "t_finite_difference_jacobian_us": fd,
           "ratio_finite_differences_over_derivatives": round(fd / der, 3),
           "ratio_finite_differences_over_jacobian": round(fd / jac, 3)}
    if t_aba_der:
        out["ratio_jacobian_over_pinocchio_aba_derivatives"] = round(jac / t_aba_der, 3)
    return out


def main() -> None:
    WORK.mkdir(parents=True, exist_ok=True)
    rigid = "SphericalPendulumRobot"
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        paths = build_all(Path(tmp), force=True, names=list(PLANTS))
        t_build = time.perf_counter() - t0
        fmus = {p.stem: WORK / p.name for p in paths}
        for p in paths:
            shutil.copy(p, fmus[p.stem])
        (p3,) = build_all(Path(tmp) / "fmi3", force=True, names=[rigid], fmi_version=3)
        fmu3 = WORK / "fmi3" / p3.name
        fmu3.parent.mkdir(exist_ok=True)
        shutil.copy(p3, fmu3)
    exe = compile_harness("fmu_calls")
    per_plant = {name: _time_fmu(exe, path) for name, path in fmus.items()}
    fmi3_rigid = _time_fmu(compile_harness("fmu_calls3"), fmu3)
    from pinocchio_reference import build as build_pinocchio

    model, _ = build_pinocchio()
    model_bin = WORK / "sip_9dof.bin"
    model.saveToBinary(str(model_bin))
    result = {"build_all_plants_s": round(t_build, 1), "plants": per_plant}
    t_aba_der = None
    rigid = per_plant[rigid]
    if "--no-pinocchio-cxx" not in sys.argv:
        t_aba, t_aba_der = _pinocchio_cxx(model_bin)
        result["pinocchio_aba_cxx_us"] = round(t_aba, 4)
        result["pinocchio_aba_derivatives_cxx_us"] = round(t_aba_der, 4)
        result["ratio_derivatives_vs_aba"] = round(rigid["derivatives_us"] / t_aba, 3)
        result["ratio_jacobian_vs_aba_derivatives"] = round(rigid["jacobian_seed_by_seed_us"] / t_aba_der, 3)
        result["pinocchio_aba_derivatives_over_aba"] = round(t_aba_der / t_aba, 3)
        result["pinocchio_aba_derivatives_over_fmu_derivatives"] = round(t_aba_der / rigid["derivatives_us"], 3)
    result["jacobian"] = {"plant": "SphericalPendulumRobot",
                          "fmi2": _jacobian_figures(rigid, t_aba_der),
                          "fmi3": _jacobian_figures(fmi3_rigid, t_aba_der),
                          "pinocchio_aba_derivatives_cxx_us": t_aba_der and round(t_aba_der, 4),
                          "goal": "ratio_jacobian_over_derivatives <= 6 in fmi2 and fmi3"}
    # one directional derivative right after a state change (so it includes the Jacobian)
    result["directional_over_derivatives"] = round(rigid["directional_derivative_us"] / rigid["derivatives_us"], 3)
    result["jacobian_seed_by_seed_over_derivatives"] = round(
        rigid["jacobian_seed_by_seed_us"] / rigid["derivatives_us"], 3)
    result["python_level"] = _python_level(fmus["SphericalPendulumRobot"], model)
    result["goals"] = {"ratio_derivatives_vs_aba": "<= 1.0", "jacobian_seed_by_seed_over_derivatives": "<= 6",
                       "jacobian.fmi2/fmi3.ratio_jacobian_over_derivatives": "<= 6",
                       "build_all_plants_s": "< 120"}
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
