"""Behaviour checks of an FMI 3.0 FMU, beside the FMI 2.0 ones of :mod:`fmu_build.validate`.

fmpy's modelDescription validation runs first (in ``validate_fmu``); here each interface the
FMU declares is loaded with fmpy and driven: instantiation and initialization, every variable
read with the getter of its type (finite values), a few steps (Co-Simulation: fmi3DoStep;
Model Exchange: explicit Euler over fmi3GetContinuousStateDerivatives) with the Float64 inputs
moving around their start values, and the FMU state saved, serialized, restored: both
continuations must equal the first one bit for bit. Array variables are read and written
whole (nValues = their element count).
"""

from __future__ import annotations

import math
from ctypes import c_double

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave

_GETTER = {"Float64": "getFloat64", "Int32": "getInt32", "Int64": "getInt64", "Boolean": "getBoolean"}


def _count(v) -> int:
    return int(np.prod(getattr(v, "shape", ()) or ()))


def _read(fmu, variables) -> np.ndarray:
    """The values of ``variables``, flattened, as floats (Booleans 0/1)."""
    out = []
    for v in variables:
        get = getattr(fmu, _GETTER.get(v.type, ""), None)
        if get is None:
            continue  # String/Binary/Clock: nothing numeric to compare
        out += [float(x) for x in get([v.valueReference], _count(v))]
    return np.array(out)


def _open(unzipdir, md, kind: str, messages: list[str]):
    """An instance of interface ``kind`` whose log messages go to ``messages``."""
    cls, iface = (FMU3Slave, md.coSimulation) if kind == "CS" else (FMU3Model, md.modelExchange)
    fmu = cls(guid=md.guid, unzipDirectory=str(unzipdir), modelIdentifier=iface.modelIdentifier,
              instanceName="validate")

    def log(_env, _status, _category, message):
        messages.append((message or b"").decode(errors="replace"))

    fmu.instantiate(loggingOn=False, logMessage=log)
    return fmu


def _advance(fmu, md, kind: str, ins, base: list[float], t0: float, n: int, dt: float) -> np.ndarray:
    """``n`` steps from ``t0`` with the Float64 inputs ``ins`` at ``base`` + 0.1 sin(20 t);
    the outputs after each step, one row per step."""
    outs = [v for v in md.modelVariables if v.causality == "output"]
    n_in = sum(map(_count, ins))
    nx = md.numberOfContinuousStates if kind == "ME" else 0
    x, dx = (c_double * max(nx, 1))(), (c_double * max(nx, 1))()
    rows = []
    for k in range(n):
        t = t0 + k * dt
        if ins:
            fmu.setFloat64([v.valueReference for v in ins],
                           [b + 0.1 * math.sin(20 * t) for b in base[:n_in]])
        if kind == "CS":
            fmu.doStep(t, dt)
        else:  # explicit Euler: enough to move the state
            fmu.getContinuousStates(x, nx)
            fmu.getContinuousStateDerivatives(dx, nx)
            for i in range(nx):
                x[i] += dt * dx[i]
            fmu.setTime(t + dt)
            fmu.setContinuousStates(x, nx)
        rows.append(_read(fmu, outs))
    return np.array(rows)


def check_behaviour(unzipdir, md, problems: list[str]) -> None:
    """Append one line per problem of the FMI 3 FMU unzipped in ``unzipdir``."""
    dt = float(md.defaultExperiment.stepSize or 1e-3) if md.defaultExperiment else 1e-3
    # Float64 inputs move around their starts (all-zero joint angles would be a singular
    # posture, where a controller rightly refuses); Boolean/Int32 inputs keep their starts
    ins = [v for v in md.modelVariables if v.causality == "input" and v.type == "Float64"]
    base = [float(x) for v in ins for x in (v.start.split() if v.start else ["0"] * _count(v))]
    for kind, iface in (("ME", md.modelExchange), ("CS", md.coSimulation)):
        if iface is None:
            continue
        messages: list[str] = []
        try:
            fmu = _open(unzipdir, md, kind, messages)
        except Exception as e:  # noqa: BLE001 - report, don't raise
            problems.append(f"{kind}: fmi3Instantiate failed: {e} {' '.join(messages)}")
            continue
        try:
            fmu.enterInitializationMode(startTime=0.0)
            fmu.exitInitializationMode()
            if kind == "ME":
                fmu.enterContinuousTimeMode()
            if not np.all(np.isfinite(_read(fmu, md.modelVariables))):
                problems.append(f"{kind}: a variable reads non-finite after initialization")
            _advance(fmu, md, kind, ins, base, 0.0, 5, dt)
            if iface.canGetAndSetFMUstate and iface.canSerializeFMUstate:
                state = fmu.getFMUState()
                first = _advance(fmu, md, kind, ins, base, 5 * dt, 10, dt)
                fmu.setFMUState(state)
                second = _advance(fmu, md, kind, ins, base, 5 * dt, 10, dt)
                restored = fmu.deserializeFMUState(fmu.serializeFMUState(state))
                fmu.setFMUState(restored)
                third = _advance(fmu, md, kind, ins, base, 5 * dt, 10, dt)
                if not np.array_equal(first, second):
                    problems.append(f"{kind}: the continuation after fmi3SetFMUState differs")
                if not np.array_equal(first, third):
                    problems.append(f"{kind}: the continuation after fmi3DeserializeFMUState "
                                    "differs")
                fmu.freeFMUState(state)
                fmu.freeFMUState(restored)
            fmu.terminate()
        except FMICallException as e:
            problems.append(f"{kind}: {e.function} returned status {e.status}: "
                            f"{' '.join(messages[-3:])}")
        finally:
            fmu.freeInstance()
