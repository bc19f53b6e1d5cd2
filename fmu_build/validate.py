"""Compliance checks of a built FMU: fmpy's modelDescription validation plus behaviour (FMI 2.0
here, FMI 3.0 in :mod:`fmu_build.validate3`).

``validate_fmu(path)`` returns one string per problem; an empty list means the FMU passed.
The behavioural checks load the binary with fmpy and call the FMI functions directly.
"""

from __future__ import annotations

import math
import shutil
from ctypes import POINTER, byref, c_double
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy import validation as fmpy_validation
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Error,
    fmi2EventInfo,
)

__all__ = ["LogCapture", "open_instance", "validate_fmu"]

FD_REL_TOL = 1e-5
_DP = POINTER(c_double)


class LogCapture:
    """fmi2CallbackFunctions whose logger records (status, category, message)."""

    def __init__(self) -> None:
        from fmpy import calloc, free

        self.messages: list[tuple[int, str, str]] = []

        def logger(_env, _name, status, category, message):
            self.messages.append((status, (category or b"").decode(), (message or b"").decode()))

        self._logger = fmi2CallbackLoggerTYPE(logger)
        self._alloc = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._free = fmi2CallbackFreeMemoryTYPE(free)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = self._alloc
        self.callbacks.freeMemory = self._free

    def text(self) -> str:
        return "\n".join(m for _, _, m in self.messages)

    def clear(self) -> None:
        self.messages.clear()


def open_instance(unzipdir, md, kind: str, log: LogCapture, name: str = "probe",
                  logging_on: bool = False):
    """Load and instantiate ``kind`` ("ME" or "CS"); the caller frees it."""
    cls, iface = (FMU2Model, md.modelExchange) if kind == "ME" else (FMU2Slave, md.coSimulation)
    fmu = cls(guid=md.guid, unzipDirectory=str(unzipdir),
              modelIdentifier=iface.modelIdentifier, instanceName=name)
    fmu.instantiate(callbacks=log.callbacks, loggingOn=logging_on)
    return fmu


def status_of(call, *args) -> int:
    """Run an fmpy method, return the FMI status (fmpy raises above fmi2Warning)."""
    try:
        r = call(*args)
    except FMICallException as e:
        return e.status
    return r if isinstance(r, int) else 0


def set_typed(fmu, variables, values) -> None:
    """Set fmpy ``ModelVariable``s of any type from floats, one fmi2Set<Type> call per type in
    order (Booleans: nonzero is true; Integers: must be whole)."""
    groups: dict[str, tuple[list[int], list]] = {}
    for v, x in zip(variables, values):
        vrs, vals = groups.setdefault(v.type, ([], []))
        vrs.append(v.valueReference)
        vals.append(bool(x) if v.type == "Boolean" else int(x) if v.type == "Integer" else float(x))
    for t, (vrs, vals) in groups.items():
        {"Real": fmu.setReal, "Integer": fmu.setInteger, "Boolean": fmu.setBoolean}[t](vrs, vals)


def get_typed(fmu, variables) -> list[float]:
    """The values of fmpy ``ModelVariable``s of any type, as floats in the given order."""
    out: list[float] = [0.0] * len(variables)
    by_type: dict[str, list[int]] = {}
    for k, v in enumerate(variables):
        by_type.setdefault(v.type, []).append(k)
    for t, ks in by_type.items():
        get = {"Real": fmu.getReal, "Integer": fmu.getInteger, "Boolean": fmu.getBoolean}[t]
        for k, x in zip(ks, get([variables[k].valueReference for k in ks])):
            out[k] = float(x)
    return out


def _initialize(fmu) -> None:
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()


def _real_vars(md):
    return [v for v in md.modelVariables if v.type == "Real"]


def _check_readable(fmu, md, kind: str, problems: list[str]) -> None:
    for v in _real_vars(md):
        try:
            val = fmu.getReal([v.valueReference])[0]
        except FMICallException as e:
            problems.append(f"{kind}: fmi2GetReal({v.name}) after initialization returned {e.status}")
            continue
        if not math.isfinite(val):
            problems.append(f"{kind}: {v.name} = {val} after initialization is not finite")


def _check_directional(fmu, md, problems: list[str]) -> None:
    """ME directional derivatives against central differences of derivatives and outputs."""
    states = [d.variable.derivative for d in md.derivatives]
    nx = len(states)
    unknowns = [d.variable for d in md.derivatives] + [o.variable for o in md.outputs]
    inputs = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    vu = [v.valueReference for v in unknowns]
    x = np.zeros(nx)
    fmu.getContinuousStates(x.ctypes.data_as(_DP), nx)

    def evaluate(xv, ui, uval):
        fmu.setContinuousStates(np.ascontiguousarray(xv).ctypes.data_as(_DP), nx)
        if ui is not None:
            fmu.setReal([ui.valueReference], [uval])
        return np.array(fmu.getReal(vu))

    u0 = {v.valueReference: fmu.getReal([v.valueReference])[0] for v in inputs}
    f0 = np.abs(evaluate(x, None, 0))
    eps = np.finfo(float).eps
    for j, known in enumerate(states + inputs):
        is_state = j < nx
        base = x[j] if is_state else u0[known.valueReference]
        h = 1e-4 * max(1.0, abs(base))
        if is_state:
            xp, xm = x.copy(), x.copy()
            xp[j] += h
            xm[j] -= h
            fd = (evaluate(xp, None, 0) - evaluate(xm, None, 0)) / (2 * h)
            evaluate(x, None, 0)
        else:
            fd = (evaluate(x, known, base + h) - evaluate(x, known, base - h)) / (2 * h)
            evaluate(x, known, base)
        dd = np.array(fmu.getDirectionalDerivative(vu, [known.valueReference], [1.0]))
        col = float(np.max(np.abs(fd)))
        # relative to the entry (or, for tiny entries, to the column) plus rounding noise
        tol = FD_REL_TOL * np.maximum(np.abs(fd), 1e-3 * col) + 100 * eps * (f0 + 1) / h
        for i in np.flatnonzero(np.abs(dd - fd) > tol):
            problems.append(
                f"ME: d {unknowns[i].name} / d {known.name} = {dd[i]:.10g} from "
                f"fmi2GetDirectionalDerivative, {fd[i]:.10g} from finite differences")


def _expect_error(problems: list[str], what: str, log: LogCapture, status: int) -> None:
    if status != fmi2Error:
        problems.append(f"{what} returned status {status}, expected fmi2Error")
    elif not log.messages:
        problems.append(f"{what} returned fmi2Error without a log message")


def _check_bad_use(unzipdir, md, kind: str, problems: list[str]) -> None:
    log = LogCapture()
    fmu = open_instance(unzipdir, md, kind, log)
    try:
        if kind == "CS":
            _expect_error(problems, "CS: fmi2DoStep before initialization", log,
                          status_of(fmu.doStep, 0.0, 1e-3))
        else:
            _expect_error(problems, "ME: fmi2EnterContinuousTimeMode before initialization", log,
                          status_of(fmu.enterContinuousTimeMode))
        fmu.reset()
        log.clear()
        _expect_error(problems, f"{kind}: fmi2ExitInitializationMode before Enter", log,
                      status_of(fmu.exitInitializationMode))
        inputs = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
        if inputs:
            fmu.reset()
            _initialize(fmu)
            log.clear()
            _expect_error(problems, f"{kind}: fmi2SetReal({inputs[0].name}, NaN)", log,
                          status_of(fmu.setReal, [inputs[0].valueReference], [float("nan")]))
            if inputs[0].name not in log.text():
                problems.append(f"{kind}: the NaN-input message does not name {inputs[0].name}")
    finally:
        fmu.fmi2FreeInstance(fmu.component)


def _outputs_vr(md) -> list[int]:
    return [o.variable.valueReference for o in md.outputs]


def _check_state_roundtrip(fmu, md, kind: str, problems: list[str]) -> None:
    """Save, continue, restore, continue again: the continuations must be identical."""
    outs = [o.variable for o in md.outputs] or [md.modelVariables[0]]
    # Real inputs move around their start values: all-zero joint angles, for example, are a
    # singular robot configuration where a controller rightly answers non-finite outputs with
    # an error (Boolean/Integer inputs keep their start values)
    in_vars = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    inputs = [v.valueReference for v in in_vars]
    base = [float(v.start or 0.0) for v in in_vars]
    dt = float(md.defaultExperiment.stepSize or 1e-3) if md.defaultExperiment else 1e-3

    def advance(t0: float, n: int) -> np.ndarray:
        rows = []
        for k in range(n):
            if inputs:
                fmu.setReal(inputs, [b + 0.1 * math.sin(20 * (t0 + k * dt)) for b in base])
            if kind == "CS":
                fmu.doStep(t0 + k * dt, dt)
            else:
                x = np.zeros(len(md.derivatives))
                dx = np.zeros_like(x)
                fmu.getContinuousStates(x.ctypes.data_as(_DP), x.size)
                fmu.getDerivatives(dx.ctypes.data_as(_DP), x.size)
                x += dt * dx  # explicit Euler: enough to move the state
                fmu.setTime(t0 + (k + 1) * dt)
                fmu.setContinuousStates(x.ctypes.data_as(_DP), x.size)
            rows.append(get_typed(fmu, outs))
        return np.array(rows)

    advance(0.0, 5)
    state = fmu.getFMUstate()
    first = advance(5 * dt, 10)
    fmu.setFMUstate(state)
    second = advance(5 * dt, 10)
    if not np.array_equal(first, second):
        problems.append(f"{kind}: the continuation after fmi2SetFMUstate differs")
    blob = fmu.serializeFMUstate(state)
    restored = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(restored)
    third = advance(5 * dt, 10)
    if not np.array_equal(first, third):
        problems.append(f"{kind}: the continuation after fmi2DeSerializeFMUstate differs")
    fmu.freeFMUstate(state)
    fmu.freeFMUstate(restored)


def _check_behaviour(unzipdir, md, problems: list[str]) -> None:
    kinds = [k for k, iface in (("ME", md.modelExchange), ("CS", md.coSimulation)) if iface]
    for kind in kinds:
        iface = md.modelExchange if kind == "ME" else md.coSimulation
        log = LogCapture()
        try:
            fmu = open_instance(unzipdir, md, kind, log)
        except Exception as e:  # noqa: BLE001 - report, don't raise
            problems.append(f"{kind}: fmi2Instantiate failed: {e} {log.text()}")
            continue
        try:
            _initialize(fmu)
            _check_readable(fmu, md, kind, problems)
            if kind == "ME":
                info = fmi2EventInfo()
                fmu.fmi2NewDiscreteStates(fmu.component, byref(info))
                fmu.enterContinuousTimeMode()
                if iface.providesDirectionalDerivative and md.derivatives:
                    _check_directional(fmu, md, problems)
            if iface.canGetAndSetFMUstate and iface.canSerializeFMUstate:
                _check_state_roundtrip(fmu, md, kind, problems)
            fmu.terminate()
        except FMICallException as e:
            problems.append(f"{kind}: {e.function} returned status {e.status}: {log.text()}")
        finally:
            fmu.fmi2FreeInstance(fmu.component)
        try:
            _check_bad_use(unzipdir, md, kind, problems)
        except FMICallException as e:
            problems.append(f"{kind}: {e.function} returned status {e.status}: {log.text()}")
    # the version functions need no instance
    if kinds:
        probe = FMU2Slave if "CS" in kinds else FMU2Model
        iface = md.coSimulation if "CS" in kinds else md.modelExchange
        f = probe(guid=md.guid, unzipDirectory=str(unzipdir), modelIdentifier=iface.modelIdentifier)
        if f.getVersion() != "2.0" or f.getTypesPlatform() != "default":
            problems.append("fmi2GetVersion/fmi2GetTypesPlatform return wrong strings")


def validate_fmu(path: str | Path) -> list[str]:
    """All problems found in the FMU at ``path`` (empty: it passed). A file that is unreadable,
    not an FMU or damaged (one line: "damaged FMU: CRC error in <member>; rebuild ..."),
    or an FMU without a binary for this platform, is reported as a problem, not raised. The
    extraction folder is removed in every case."""
    from .files import FmuArchiveError, check_fmu_archive, extract_fmu

    path = str(path)
    try:
        check_fmu_archive(path)  # before fmpy, whose errors on broken archives are raw
    except FmuArchiveError as e:
        return [e.problem]
    try:
        problems = list(fmpy_validation.validate_fmu(path))
        if problems:
            return problems
        md = read_model_description(path)
    except Exception as e:  # noqa: BLE001 - fmpy raises plain Exceptions for broken archives
        return [f"cannot read the FMU: {e}"]
    if md.fmiVersion not in ("2.0", "3.0"):
        return [f"fmiVersion is {md.fmiVersion}, expected 2.0 or 3.0"]
    try:
        unzipdir = extract_fmu(path, prefix="sip-cosim-validate-")
    except FmuArchiveError as e:
        return [e.problem]
    except OSError as e:
        return [f"cannot extract the FMU: {e}"]
    try:
        if md.fmiVersion == "3.0":
            from .validate3 import check_behaviour

            check_behaviour(unzipdir, md, problems)
        else:
            _check_behaviour(unzipdir, md, problems)
    except Exception as e:  # noqa: BLE001 - e.g. no binary for this platform
        if not any(str(e) in p for p in problems):  # one line per problem
            problems.append(f"cannot load the FMU's binary: {e}")
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
    return problems
