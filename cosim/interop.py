"""Run a resolved scenario in OSP libcosim (through ``libcosimpy``) for cross-checks.

``run_libcosim(resolved)`` builds a libcosim execution from the same scenario our master runs:
one local slave per FMU instance, the scenario's parameters and start values as libcosim
initial values, the scenario's connections, and a time-series observer on the recorded
variables. It returns a :class:`cosim.master.SimulationResult` (``coupling = "libcosim"``), so
the two engines' recordings can be compared row by row.

What libcosim's fixed-step algorithm does (libcosim ``fixed_step_algorithm``), and why it
matches our ``coupling = "jacobi"``:

- initialization: ``fmi2SetupExperiment`` + ``fmi2EnterInitializationMode`` for every FMU,
  the initial values set, then N rounds (N = number of FMUs) of "set inputs, get outputs,
  transfer every connection", then ``fmi2ExitInitializationMode``. For a connection graph
  without algebraic loops this reaches the same consistent values as our one Gauss-Seidel pass
  in initialization mode;
- each step ``t_k -> t_k + h``: every FMU gets its inputs set from the last transfer, does
  ``fmi2DoStep(t_k, h)``, its outputs are read; only then are all connections transferred.
  So an FMU's inputs during step k are its sources' outputs read at t_k before anything was
  set at t_k: exactly our Jacobi exchange (read every output, then set every input, then step);
- the observer samples after the initialization (step 0, t_0) and after every step (t_k, k >= 1)
  the values libcosim read after ``fmi2DoStep``. For an *output* that is the value at t_k,
  as in our recording. For a connected *input* it is the value the FMU held during the step
  that just ended (set at t_{k-1}); our master records at t_k the value being set at t_k.
  ``inputs="source"`` (the default) therefore records a connected input through its source
  output, which is what our master records; ``inputs="fmu"`` records what the FMU holds
  (then row k >= 1 equals our row k - 1, and row 0 equals our row 0).

Time is an integer number of nanoseconds in libcosim; the step size must be a whole number of
nanoseconds and the start time 0 (``CosimExecution.from_step_size``). libcosim calls
``fmi2DoStep(t_k, t_{k+1} - t_k)`` with ``t_k = k h_ns / 1e9`` in double, our master
``fmi2DoStep(t_0 + k h, h)``: from the first k where these differ in the last bit
(:func:`first_inexact_step`, k = 8 for 1 ms) the plants integrate with a step size one ulp
off, so the recordings agree to rounding (1e-13 over 2 s of the TVLQR loop), not bit for bit.
Our FMUs accept a time mismatch up to 1e-9 s and look up tables by rounding.

libcosimpy 0.0.6 notes: ``CosimObserver.time_series_real_samples`` trims its result by
counting zero step numbers and so drops the last sample when step 0 is included; this module
calls ``cosim_observer_slave_get_real_samples`` itself and uses the count it returns. There
is no Boolean time series in libcosimc (and an execution cannot be initialized without taking
a step, so a last-value observer cannot sample t_0): an explicitly requested variable must be
Real or Integer; of the scenario's default recording the Boolean flags (``supervisor.enable``)
are left out (``LibcosimRun.unrecorded``), and :func:`compare_results` compares the variables
both recordings have.
"""

from __future__ import annotations

import time
from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32
from dataclasses import dataclass

import numpy as np

from .master import SimulationResult
from .scenario import ResolvedScenario, Scenario, metric_refs, parse_scenario

NS = 1_000_000_000

# FMUs of the cross-check systems (fmu_catalog.build.build_all names)
TVLQR_LOOP_FMUS = ["SphericalPendulumRobot", "SwingUpLQR", "Disturbance"]

TVLQR_LOOP_TOML = """\
# The cross-check system: rigid plant + swing-up TVLQR with the plant's q, qd fed back directly
# (ideal sensors without the Sensors FMU, so Jacobi coupling adds one step of delay, with which
# the loop stays stable over the whole 2 s trajectory) + disturbance pulses on the rod end.
name = "interop-tvlqr-loop"
description = "plant + TVLQR + disturbance pulses, for engine cross-checks (Jacobi coupling)"
stop_time = {stop_time!r}
step_size = 0.001
coupling = "jacobi"
fmu_dir = "{fmu_dir}"

[fmus.plant]
file = "SphericalPendulumRobot.fmu"
[fmus.swingup]
file = "SwingUpLQR.fmu"
[fmus.disturbance]
file = "Disturbance.fmu"
parameters = {{ "t_start[1..2]" = [0.3, 0.6], "duration[1..2]" = [0.05, 0.05], \
"F_x[1..2]" = [{pulse!r}, 0.0], "F_y[1..2]" = [0.0, {pulse!r}] }}

[[connections]]
from = "plant.q[1..9]"
to = "swingup.q_meas[1..9]"
[[connections]]
from = "plant.qd[1..9]"
to = "swingup.qd_meas[1..9]"
[[connections]]
from = "swingup.tau[1..7]"
to = "plant.tau[1..7]"
[[connections]]
from = "disturbance.F_ext[1..2]"
to = "plant.F_ext[1..2]"

[record]
variables = ["plant.q[1..9]", "plant.qd[1..9]", "plant.r[1..3]", "plant.tau[1..7]",
             "plant.F_ext[1..2]", "swingup.u_lqr[1..7]", "swingup.q_d[1..9]",
             "swingup.qd_d[1..9]"]
"""


def tvlqr_loop_scenario(fmu_dir, stop_time: float = 2.0, pulse: float = 0.1) -> Scenario:
    """The plant + TVLQR + disturbance system of :data:`TVLQR_LOOP_TOML` as a Scenario."""
    text = TVLQR_LOOP_TOML.format(stop_time=float(stop_time), fmu_dir=str(fmu_dir),
                                  pulse=float(pulse))
    return parse_scenario(text, source="<interop-tvlqr-loop>")


def libcosim_available() -> bool:
    try:
        import libcosimpy.CosimExecution  # noqa: F401
    except Exception:  # noqa: BLE001 - a missing wheel or a broken shared library
        return False
    return True


def libcosim_version() -> str:
    from importlib.metadata import version

    return version("libcosimpy")


class LibcosimError(RuntimeError):
    """libcosim refused a call; carries libcosimc's last error message."""


def _last_error() -> str:
    from libcosimpy._internal import get_last_error_message

    try:
        return get_last_error_message()
    except Exception:  # noqa: BLE001
        return "(no message)"


def _vtype(var) -> str:
    return "Integer" if var.type == "Enumeration" else var.type


@dataclass
class _Observed:
    index: int        # slave index
    vr: int
    vtype: str        # Real | Integer | Boolean


class LibcosimRun:
    """A configured libcosim execution for one resolved scenario (call :meth:`run` once)."""

    def __init__(self, resolved: ResolvedScenario, *, inputs: str = "source",
                 record: list[tuple[str, str]] | None = None, stop_time: float | None = None,
                 log_level: str = "WARNING"):
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimSlave import CosimLocalSlave

        if inputs not in ("source", "fmu"):
            raise ValueError(f'inputs = {inputs!r}: expected "source" or "fmu"')
        s = resolved.scenario
        self.resolved, self.scenario = resolved, s
        self.h_ns = int(round(s.step_size * NS))
        if abs(self.h_ns / NS - s.step_size) > 1e-15 * max(1.0, s.step_size) or self.h_ns < 1:
            raise ValueError(f"step_size = {s.step_size} s is not a whole number of nanoseconds")
        if s.start_time != 0.0:
            raise ValueError(f"start_time = {s.start_time}: libcosimpy's execution starts at 0")
        log_output_level(getattr(CosimLogLevel, log_level))

        t0 = time.perf_counter()
        self.execution = ex = CosimExecution.from_step_size(self.h_ns)
        self._slaves = []
        self.index: dict[str, int] = {}
        for name in resolved.models:
            slave = CosimLocalSlave(fmu_path=str(resolved.fmu_paths[name].resolve()),
                                    instance_name=name)
            self._slaves.append(slave)  # keep alive until the execution is gone
            i = ex.add_local_slave(slave)
            if i < 0:
                raise LibcosimError(f"libcosim could not load FMU {name!r} "
                                    f"({resolved.fmu_paths[name]}): {_last_error()}")
            self.index[name] = i
            lc_vars = {v.name.decode(): v.reference for v in ex.slave_variables(i)}
            for vname, var in resolved.models[name].variables.items():
                if lc_vars.get(vname, var.valueReference) != var.valueReference:
                    raise LibcosimError(f"{name}.{vname}: libcosim sees value reference "
                                        f"{lc_vars[vname]}, fmpy {var.valueReference}")

        # parameters and start values (libcosim applies them in initialization mode)
        for name, spec in s.fmus.items():
            if name not in self.index:
                continue
            i = self.index[name]
            for pname, val in spec.parameters.items():
                var = resolved.variable(name, pname)
                vt, vr = var.type, var.valueReference
                if vt == "Real":
                    ok = ex.real_initial_value(i, vr, float(val))
                elif vt in ("Integer", "Enumeration"):
                    ok = ex.integer_initial_value(i, vr, int(val))
                elif vt == "Boolean":
                    ok = ex.boolean_initial_value(i, vr, bool(val))
                else:
                    ok = ex.string_initial_value(i, vr, str(val))
                if not ok:
                    raise LibcosimError(f"{name}.{pname} = {val!r}: {_last_error()}")

        connect = {"Real": ex.connect_real_variables, "Integer": ex.connect_integer_variables,
                   "Boolean": ex.connect_boolean_variables}
        self.conn_src = {}
        for c in s.connections:
            vs = resolved.variable(*c.src)
            vd = resolved.variable(*c.dst)
            rc = connect[_vtype(vs)](self.index[c.src[0]], vs.valueReference,
                                     self.index[c.dst[0]], vd.valueReference)
            if rc != 0:
                raise LibcosimError(f"connection {c}: {_last_error()}")
            self.conn_src[c.dst] = c.src

        self._observe(record, inputs, stop_time)
        self.setup_seconds = time.perf_counter() - t0

    def _observe(self, record: list[tuple[str, str]] | None, inputs: str,
                 stop_time: float | None) -> None:
        """What to record, as our master (scenario variables, then metric signals), and the
        time-series observer for it; needs ``execution``, ``index``, ``conn_src``."""
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimObserver import CosimObserver

        resolved, s, ex = self.resolved, self.scenario, self.execution
        explicit = record is not None
        if record is None:
            record = [r for r, _ in s.record]
            record += [r for r in metric_refs(s.metrics) if r not in record]
            if not record:
                record = [(f, o) for f, m in resolved.models.items() for o in sorted(m.outputs)]
        self.recorded = list(dict.fromkeys(record))
        self.unrecorded: list[str] = []
        if not explicit:  # Boolean flags of the scenario's recording: no libcosim time series
            def source(f, v):
                src = self.conn_src.get((f, v)) if inputs == "source" else None
                return src or (f, v)
            keep = [r for r in self.recorded if _vtype(resolved.variable(*source(*r))) != "Boolean"]
            self.unrecorded = [f"{f}.{v}" for f, v in self.recorded if (f, v) not in keep]
            self.recorded = keep
        self.observed: list[_Observed] = []
        for f, v in self.recorded:
            src = self.conn_src.get((f, v)) if inputs == "source" else None
            of, ov = src or (f, v)
            var = resolved.variable(of, ov)
            self.observed.append(_Observed(self.index[of], var.valueReference, _vtype(var)))
        bad = [f"{f}.{v}" for (f, v), o in zip(self.recorded, self.observed)
               if o.vtype == "Boolean"]
        if bad:
            raise ValueError(f"libcosimc has no Boolean time series; cannot record {bad}")
        self.n_steps = (s.n_steps if stop_time is None
                        else int(round((stop_time - s.start_time) / s.step_size)))
        if self.n_steps < 2:
            raise ValueError(f"{self.n_steps} steps: libcosim runs need at least 2")
        self.observer = CosimObserver.create_time_series(self.n_steps + 1)
        # added before start_time_series: libcosim tells the observer about its slaves then
        if not ex.add_observer(self.observer):
            raise LibcosimError(f"cannot add the observer: {_last_error()}")
        for o in {(o.index, o.vr, o.vtype): o for o in self.observed}.values():
            vt = CosimVariableType.REAL if o.vtype == "Real" else CosimVariableType.INTEGER
            if not self.observer.start_time_series(o.index, o.vr, vt):
                raise LibcosimError(f"cannot observe slave {o.index} vr {o.vr}: "
                                    f"{_last_error()}")

    # -- reading the time-series observer

    def _samples(self, o: _Observed, n: int):
        from libcosimpy._internal import libcosimc, wrap_function
        from libcosimpy.CosimObserver import CosimObserver

        ctype = c_double if o.vtype == "Real" else c_int
        fname = ("cosim_observer_slave_get_real_samples" if o.vtype == "Real"
                 else "cosim_observer_slave_get_integer_samples")
        fn = wrap_function(lib=libcosimc(), funcname=fname,
                           argtypes=[POINTER(CosimObserver), c_int, c_uint32, c_int64, c_size_t,
                                     ctype * n, c_int64 * n, c_int64 * n],
                           restype=c_int64)
        values, steps, times = (ctype * n)(), (c_int64 * n)(), (c_int64 * n)()
        got = fn(self.observer.ptr(), o.index, o.vr, 0, n, values, steps, times)
        if got < 0:
            raise LibcosimError(f"cannot read samples of slave {o.index} vr {o.vr}: "
                                f"{_last_error()}")
        return (np.frombuffer(times, dtype=np.int64)[:got].copy(),
                np.frombuffer(steps, dtype=np.int64)[:got].copy(),
                np.array(values[:got], dtype=float))

    def run(self) -> SimulationResult:
        s, ex, n = self.scenario, self.execution, self.n_steps
        names = [f"{f}.{v}" for f, v in self.recorded]
        units = [self.resolved.unit(f, v) for f, v in self.recorded]
        # the first step also initializes (libcosim has no separate call): time it apart
        t0 = time.perf_counter()
        for count in (1, n - 1):
            if count and not ex.step(count):
                raise LibcosimError(f"stepping failed at t = {ex.status().current_time} ns: "
                                    f"{_last_error()}")
            if count == 1:
                t1 = time.perf_counter()
        loop = time.perf_counter() - t1
        values = np.full((n + 1, len(names)), np.nan)
        t_ns = np.arange(n + 1, dtype=np.int64) * self.h_ns
        for j, o in enumerate(self.observed):
            tt, steps, v = self._samples(o, n + 1)
            if len(v) != n + 1 or not np.array_equal(steps, np.arange(n + 1)):
                raise LibcosimError(f"{names[j]}: observer returned {len(v)} samples "
                                    f"(steps {steps[:3]}...), expected {n + 1}")
            if not np.array_equal(tt, t_ns):
                raise LibcosimError(f"{names[j]}: observer time points are not k * h")
            values[:, j] = v
        # the scenario's record interval: every k-th point and the last one
        keep = [k for k in range(n + 1) if k % s.record_interval == 0 or k == n]
        res = SimulationResult(t_ns[keep] / NS, names, units, values[keep], "libcosim",
                               s.step_size, n, init_seconds=self.setup_seconds + (t1 - t0),
                               loop_seconds=loop)
        res.time_ns = t_ns[keep]   # libcosim's exact time points
        res.loop_steps = n - 1     # loop_seconds covers steps 2..n (step 1 initializes)
        return res


def run_libcosim(resolved: ResolvedScenario, *, inputs: str = "source",
                 record: list[tuple[str, str]] | None = None, stop_time: float | None = None,
                 log_level: str = "WARNING") -> SimulationResult:
    """Run ``resolved`` in libcosim (the scenario's horizon unless ``stop_time``).

    ``record``: (fmu, variable) pairs, default the scenario's recorded variables and metric
    signals as in our master; ``inputs``: "source" or "fmu" (see the module docstring).
    """
    return LibcosimRun(resolved, inputs=inputs, record=record, stop_time=stop_time,
                       log_level=log_level).run()


def first_inexact_step(step_size: float, n_steps: int, start_time: float = 0.0) -> int | None:
    """The first step k whose ``fmi2DoStep`` arguments differ between the two engines.

    Our master calls ``fmi2DoStep(t_0 + k h, h)``; libcosim calls ``fmi2DoStep(t_k, t_{k+1} -
    t_k)`` with ``t_k = k h_ns / 1e9`` in double (libcosim's ``to_double_duration``), so its
    step size is not exactly h once rounding of t_k sets in. Recorded rows 0..k are therefore
    bit-identical between the engines; later rows agree to rounding. None if all agree.
    """
    h_ns = int(round(step_size * NS))
    k = np.arange(n_steps + 1, dtype=np.int64)
    t_lc = (k * h_ns) / NS          # as std::chrono: integer count / 1e9 in double
    ours = start_time + k * step_size
    bad = np.nonzero((t_lc[:-1] != ours[:-1]) | (np.diff(t_lc) != step_size))[0]
    return int(bad[0]) if bad.size else None


def compare_results(ours: SimulationResult, theirs: SimulationResult) -> dict:
    """Row-by-row comparison of two recordings on the same grid, over the variables both have
    (in the order of ``ours``; ``not_compared`` lists the others, e.g. the Boolean flags a
    libcosim run cannot record)."""
    common = [n for n in ours.names if n in set(theirs.names)]
    if not common:
        raise ValueError("the recordings have no variable in common")
    a = ours.values[:, [ours.names.index(n) for n in common]]
    b = theirs.values[:, [theirs.names.index(n) for n in common]]
    if a.shape != b.shape:
        raise ValueError(f"shapes differ: {a.shape} vs {b.shape}")
    d = np.abs(a - b)
    j = int(np.nanargmax(d.max(axis=0))) if d.size else 0
    k = int(np.nanargmax(d[:, j])) if d.size else 0
    return {"max_abs_diff": float(np.nanmax(d)) if d.size else 0.0,
            "worst_variable": common[j] if d.size else None,
            "worst_time_s": float(ours.time[k]) if d.size else None,
            "max_time_diff_s": float(np.max(np.abs(ours.time - theirs.time))),
            "rows": int(d.shape[0]), "variables": int(d.shape[1]),
            "not_compared": sorted(set(ours.names) ^ set(theirs.names))}
