"""Master overhead per communication step with N trivial FMUs (DESIGN.md section 8).

Prints one JSON object. Every figure is measured in this run on the same FMUs and the same
exchange (a plant integrator and N-1 gains in a feedthrough chain closing the loop):

- ``master_us_per_step``: ``cosim.master`` (Gauss-Seidel, one recorded variable per step) with
  its default loop (the C kernel of ``cosim/fastloop.c`` when it builds, ``master_loop``), and
  ``master_python_us_per_step`` with its Python loop (``Master(fast=False)``);
- ``fmpy_highlevel_us_per_step``: a hand-written loop with ``FMU2Slave.getReal/setReal/doStep``;
- ``fmpy_method_us_per_step``: a hand-written loop with fmpy's ``fmu.fmi2GetReal(fmu.component,
  ...)`` methods and ctypes buffers allocated once;
- ``raw_ctypes_us_per_step``: the same loop on the shared library's function pointers (the
  floor for any ctypes master);
- ``fmu_only_us_per_step``: the N doStep calls alone, raw (what the FMUs themselves cost
  plus one ctypes call each), so ``master_python_overhead_us_per_step`` = Python loop -
  fmu_only; ``master_fmu_calls_us_per_step``: every FMU call of the exchange timed inside the C
  kernel, so ``master_overhead_us_per_step`` = master - that (what the kernel itself adds).

With ``--scenario NAME`` (default thesis-stabilization; ``--fmu-dir``, default build/fmus) the
JSON also holds, on that scenario's real FMUs (the whole run, best of ``--repeat``, both loops
alternating in the same process):

- ``scenario_us_per_step`` / ``scenario_real_time_factor``: the default loop (C kernel);
- ``scenario_python_us_per_step`` / ``scenario_python_real_time_factor``: the Python loop;
- ``scenario_fmu_us_per_step``: the FMUs' own time, i.e. every fmi2Get/Set/DoStep call of the
  exchange timed inside the C kernel (``Master(profile=True)``; each call's figure includes
  about one clock read, ~20 ns), so it includes the outputs the FMUs compute lazily in
  fmi2GetReal; ``scenario_fmu_us_by_call``: the same per FMU and call;
- ``scenario_master_share`` / ``scenario_python_master_share``: 1 - FMU time / loop time, and
  ``scenario_kernel_overhead_us_per_step`` = kernel loop - FMU time. With the kernel this is
  within the noise of the two measurements (about +-0.5 us/step; the share is clipped at 0):
  ``master_us_per_step`` on trivial FMUs bounds what the kernel adds from above.

Usage: ``python benchmarks/bench_master.py [--fmus 6] [--steps 20000] [--repeat 3]
[--scenario thesis-stabilization --fmu-dir build/fmus]``
"""

from __future__ import annotations

import argparse
import ctypes
import json
import platform
import shutil
import sys
import tempfile
import time
from ctypes import c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "cosim"))


def build(out: Path) -> tuple[Path, Path]:
    from cosim_test_models import gain, integrator  # tests/cosim/cosim_test_models.py

    from fmu_build.fmu import build_fmu

    return build_fmu(integrator(), out), build_fmu(gain(), out)


def scenario_text(n: int, fmu_dir: Path, h: float, steps: int, coupling: str = "gauss-seidel") -> str:
    """A chain of an integrator and n - 1 gains closed into a loop (also used by bench_libcosim)."""
    lines = [f'name = "bench-{n}"', f"stop_time = {steps * h!r}", f"step_size = {h!r}",
             f'coupling = "{coupling}"', f'fmu_dir = "{fmu_dir}"',
             "[fmus.plant]", 'file = "Integrator.fmu"',
             f"parameters = {{ a = 0.0, b = 1.0, h_int = {h!r} }}"]
    for i in range(1, n):
        lines += [f"[fmus.g{i}]", 'file = "Gain.fmu"',
                  f"parameters = {{ k = {-1.0 if i == 1 else 1.0}, h_int = {h!r} }}"]
    src = "plant.x"
    for i in range(1, n):
        lines += ["[[connections]]", f'from = "{src}"', f'to = "g{i}.u"']
        src = f"g{i}.y"
    lines += ["[[connections]]", f'from = "{src}"', 'to = "plant.u"']
    lines += ["[record]", 'variables = ["plant.x"]']
    return "\n".join(lines) + "\n"


class Hand:
    """The same system driven by hand-written loops (three ways of calling fmpy)."""

    def __init__(self, fmus: list[tuple[str, Path]], h: float):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.dirs, self.insts = [], []
        for name, path in fmus:
            md = read_model_description(str(path))
            d = extract(str(path))
            self.dirs.append(d)
            f = FMU2Slave(guid=md.guid, unzipDirectory=d, instanceName=name,
                          modelIdentifier=md.coSimulation.modelIdentifier)
            f.instantiate()
            vr = {v.name: v.valueReference for v in md.modelVariables}
            f.setupExperiment(startTime=0.0)
            f.enterInitializationMode()
            f.setReal([vr["h_int"]], [h])
            if name.startswith("g"):
                f.setReal([vr["k"]], [-1.0 if name == "g1" else 1.0])
            f.exitInitializationMode()
            self.insts.append((f, vr))
        self.h = h

    def close(self):
        for f, _ in self.insts:
            f.terminate()
            f.freeInstance()
        for d in self.dirs:
            shutil.rmtree(d, ignore_errors=True)

    def highlevel(self, steps: int, t0: float) -> float:
        (plant, pv), gains = self.insts[0], self.insts[1:]
        x_vr, u_vr = [pv["x"]], [pv["u"]]
        g = [(f, [v["u"]], [v["y"]]) for f, v in gains]
        h = self.h
        tic = time.perf_counter()
        for k in range(steps):
            t = t0 + k * h
            val = plant.getReal(x_vr)
            for f, uvr, yvr in g:
                f.setReal(uvr, val)
                val = f.getReal(yvr)
            plant.setReal(u_vr, val)
            plant.doStep(t, h)
            for f, _, _ in g:
                f.doStep(t, h)
        return time.perf_counter() - tic

    def _buffers(self):
        bufs = []
        for f, v in self.insts:
            names = ["x", "u"] if "x" in v else ["u", "y"]
            bufs.append({n: ((c_uint * 1)(v[n]), (c_double * 1)()) for n in names})
        return bufs

    def methods(self, steps: int, t0: float) -> float:
        bufs = self._buffers()
        (plant, _), gains = self.insts[0], self.insts[1:]
        pc, px, pu = plant.component, bufs[0]["x"], bufs[0]["u"]
        g = [(f, f.component, b["u"], b["y"]) for (f, _), b in zip(gains, bufs[1:])]
        h = self.h
        tic = time.perf_counter()
        for k in range(steps):
            t = t0 + k * h
            plant.fmi2GetReal(pc, px[0], 1, px[1])
            src = px[1]
            for f, c, (uvr, ub), (yvr, yb) in g:
                ub[0] = src[0]
                f.fmi2SetReal(c, uvr, 1, ub)
                f.fmi2GetReal(c, yvr, 1, yb)
                src = yb
            pu[1][0] = src[0]
            plant.fmi2SetReal(pc, pu[0], 1, pu[1])
            plant.fmi2DoStep(pc, t, h, 1)
            for f, c, _, _ in g:
                f.fmi2DoStep(c, t, h, 1)
        return time.perf_counter() - tic

    def raw(self, steps: int, t0: float, only_steps: bool = False) -> float:
        def fn(f, name, argtypes):
            p = f.dll[name]
            p.argtypes, p.restype = argtypes, c_int
            return p

        get = [c_void_p, c_void_p, c_size_t, c_void_p]
        step_t = [c_void_p, c_double, c_double, c_int]
        bufs = self._buffers()
        addr = ctypes.addressof
        items = []
        for (f, _), b in zip(self.insts, bufs):
            items.append((f.component, fn(f, "fmi2GetReal", get), fn(f, "fmi2SetReal", get),
                          fn(f, "fmi2DoStep", step_t),
                          {n: (addr(vr), addr(buf), buf) for n, (vr, buf) in b.items()}))
        (pc, pget, pset, _, pb), g = items[0], items[1:]
        steps_l = [(s, c) for c, _, _, s, _ in items]
        h = self.h
        tic = time.perf_counter()
        if only_steps:
            for k in range(steps):
                t = t0 + k * h
                for s, c in steps_l:
                    s(c, t, h, 1)
            return time.perf_counter() - tic
        for k in range(steps):
            t = t0 + k * h
            pget(pc, pb["x"][0], 1, pb["x"][1])
            src = pb["x"][2]
            for c, gget, gset, _, b in g:
                b["u"][2][0] = src[0]
                gset(c, b["u"][0], 1, b["u"][1])
                gget(c, b["y"][0], 1, b["y"][1])
                src = b["y"][2]
            pb["u"][2][0] = src[0]
            pset(pc, pb["u"][0], 1, pb["u"][1])
            for s, c in steps_l:
                s(c, t, h, 1)
        return time.perf_counter() - tic


def scenario_figures(name: str, fmu_dir: Path, repeat: int) -> dict:
    """Both loops on a scenario's real FMUs, and the FMUs' own share timed in the kernel."""
    from cosim import fastloop
    from cosim.master import Master
    from cosim.scenario import load_scenario, resolve

    from fmu_catalog.build import build_all

    build_all(fmu_dir)
    sc = resolve(load_scenario(name), fmu_dir=fmu_dir)
    h = sc.scenario.step_size
    fast, slow, loop = [], [], "python"
    for _ in range(max(1, repeat)):
        r = Master(sc, quiet=True).run()
        fast.append(r.loop_seconds / r.steps)
        loop = r.loop
        r = Master(sc, quiet=True, fast=False).run()
        slow.append(r.loop_seconds / r.steps)
    out = {"scenario": name, "scenario_fmus": len(sc.models), "scenario_steps": r.steps,
           "scenario_loop": loop}
    if loop != "c":
        out["scenario_kernel_unavailable"] = fastloop.unavailable_reason()
    t_fast, t_slow = min(fast), min(slow)
    out["scenario_us_per_step"] = round(t_fast * 1e6, 2)
    out["scenario_real_time_factor"] = round(h / t_fast, 1)
    out["scenario_python_us_per_step"] = round(t_slow * 1e6, 2)
    out["scenario_python_real_time_factor"] = round(h / t_slow, 1)
    out["scenario_speedup"] = round(t_slow / t_fast, 2)
    if loop == "c":
        prof = None
        for _ in range(max(1, repeat)):  # the least disturbed profile
            p = Master(sc, quiet=True, profile=True).run().profile
            fmu = sum(us for lab, us in p if not lab.startswith("record"))
            if prof is None or fmu < prof[0]:
                prof = (fmu, p)
        fmu_us, p = prof
        by_call: dict[str, float] = {}
        for lab, us in p:
            if lab.startswith("record"):
                continue
            fmu_name, call = lab.split(": ", 1)
            key = f"{fmu_name}.{call.split('(')[0]}"
            by_call[key] = by_call.get(key, 0.0) + us
        out["scenario_fmu_us_per_step"] = round(fmu_us, 2)
        out["scenario_fmu_us_by_call"] = {k: round(v, 2) for k, v in by_call.items()}
        out["scenario_kernel_overhead_us_per_step"] = round(t_fast * 1e6 - fmu_us, 2)
        out["scenario_master_share"] = round(max(0.0, 1 - fmu_us * 1e-6 / t_fast), 3)
        out["scenario_python_master_share"] = round(max(0.0, 1 - fmu_us * 1e-6 / t_slow), 3)
        out["scenario_fmu_ceiling_real_time_factor"] = round(h / (fmu_us * 1e-6), 1)
    out["goal_real_time_factor"] = ">= 50"
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmus", type=int, default=6, help="number of FMUs (>= 2)")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    ap.add_argument("--scenario", default="thesis-stabilization",
                    help="also time this scenario's real FMUs (default: the default scenario; '' = off)")
    ap.add_argument("--fmu-dir", default="build/fmus", help="FMU folder for --scenario (built if missing)")
    args = ap.parse_args(argv)
    n, steps, h = max(2, args.fmus), args.steps, 1e-3

    from cosim.master import Master
    from cosim.scenario import parse_scenario, resolve

    tmp = Path(tempfile.mkdtemp(prefix="bench-master-"))
    try:
        integ, gain = build(tmp)
        res = resolve(parse_scenario(scenario_text(n, tmp, h, steps), source="<bench>"))
        master, master_py, loop = [], [], "python"
        for _ in range(args.repeat):
            r = Master(res, quiet=True).run()
            master.append(r.loop_seconds / r.steps)
            loop = r.loop
            r = Master(res, quiet=True, fast=False).run()
            master_py.append(r.loop_seconds / r.steps)
        fmu_in_kernel = []
        if loop == "c":
            for _ in range(args.repeat):
                prof = Master(res, quiet=True, profile=True).run().profile
                fmu_in_kernel.append(sum(v for lab, v in prof if not lab.startswith("record"))
                                     * 1e-6)
        hand = Hand([("plant", integ)] + [(f"g{i}", gain) for i in range(1, n)], h)
        t0 = 0.0
        timings = {"highlevel": [], "methods": [], "raw": [], "steps": []}
        for _ in range(args.repeat):
            for key, f in (("highlevel", hand.highlevel), ("methods", hand.methods),
                           ("raw", hand.raw)):
                timings[key].append(f(steps, t0) / steps)
                t0 += steps * h
            timings["steps"].append(hand.raw(steps, t0, only_steps=True) / steps)
            t0 += steps * h
        hand.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    us = lambda v: round(min(v) * 1e6, 2)  # noqa: E731
    out = {
        "benchmark": "master_overhead",
        "fmus": n,
        "steps": steps,
        "step_size_s": h,
        "master_us_per_step": us(master),
        "master_loop": loop,
        "master_python_us_per_step": us(master_py),
        "fmpy_highlevel_us_per_step": us(timings["highlevel"]),
        "fmpy_method_us_per_step": us(timings["methods"]),
        "raw_ctypes_us_per_step": us(timings["raw"]),
        "fmu_only_us_per_step": us(timings["steps"]),
    }
    if fmu_in_kernel:  # the FMU calls timed in C: what the kernel adds is the rest
        out["master_fmu_calls_us_per_step"] = us(fmu_in_kernel)
        out["master_overhead_us_per_step"] = round(
            out["master_us_per_step"] - out["master_fmu_calls_us_per_step"], 2)
    else:
        out["master_overhead_us_per_step"] = round(
            out["master_us_per_step"] - out["fmu_only_us_per_step"], 2)
    out["master_python_overhead_us_per_step"] = round(
        out["master_python_us_per_step"] - out["fmu_only_us_per_step"], 2)
    out["highlevel_overhead_us_per_step"] = round(
        out["fmpy_highlevel_us_per_step"] - out["fmu_only_us_per_step"], 2)
    out["speedup_vs_highlevel"] = round(out["fmpy_highlevel_us_per_step"] / out["master_us_per_step"], 2)
    out["real_time_ceiling_x"] = round(h * 1e6 / out["master_us_per_step"], 1)
    if args.scenario:
        out.update(scenario_figures(args.scenario, Path(args.fmu_dir), args.repeat))
    out["python"] = platform.python_version()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
