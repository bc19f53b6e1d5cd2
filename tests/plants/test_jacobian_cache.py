"""fmi2GetDirectionalDerivative answered from a Jacobian computed once per state (issue 12, 4).

The robot plants carry the analytic Jacobian of sip_physics/dynamics_derivatives.py; the
FMU evaluates it once after x, u or p changed (every such change clears the cache, as it clears
the derivatives' cache), keeps the rows of the last list of unknowns, and answers each seed from
the Jacobian's columns.
Checked against three independent references: CasADi's automatic Jacobian of the same
equations, the forward-mode (jtimes) function the FMU used before, and central finite
differences of fmi2GetDerivatives; and the cache must follow every change of x, u, p and FMU
state.
"""

from __future__ import annotations

import ctypes

import casadi as ca
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Model

from fmu_build.codegen import _continuous_functions, column

ROBOTS = ["SphericalPendulumRobot", "SphericalPendulumRobotElastic"]
# friction on (the default parameter set has none), so that its derivative is exercised too
FRICTION = {**{f"fv[{j}]": 0.3 + 0.05 * j for j in range(1, 10)},
            **{f"fc[{j}]": 0.2 + 0.02 * j for j in range(1, 10)}}


def _instance(plant, params):
    fmu = FMU2Model(guid=plant.md.guid, unzipDirectory=plant.dir, instanceName="jac",
                    modelIdentifier=plant.md.modelExchange.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([plant.vr[k] for k in params], list(params.values()))
    fmu.exitInitializationMode()
    fmu.enterContinuousTimeMode()
    return fmu


def _p(plant, params):
    return np.array([params.get(v.name, v.start) for v in plant.defn.parameters], float)


def _state(plant, rng):
    d = plant.defn
    x = rng.uniform(-2.0, 2.0, d.x.numel())
    if d.name == "SphericalPendulumRobotElastic":
        x[18:25] = x[:7] + rng.uniform(-0.01, 0.01, 7)
    return x, rng.uniform(-5, 5, d.u.numel())


def _set(fmu, plant, x, u):
    n = x.size
    fmu.setReal(plant.vrs(plant.defn.inputs), list(u))
    fmu.setContinuousStates((ctypes.c_double * n)(*x), n)


def _columns(fmu, plant):
    """The full d(xdot; y)/d(x; u), one call per unit seed as CVODE-type importers do."""
    d = plant.defn
    unknowns = [plant.vr[f"der({v.name})"] for v in d.states] + plant.vrs(d.outputs)
    knowns = plant.vrs(d.states) + plant.vrs(d.inputs)
    return np.array([fmu.getDirectionalDerivative(unknowns, [k], [1.0]) for k in knowns]).T


def _casadi_jacobian(plant):
    d = plant.defn
    J = ca.jacobian(ca.vertcat(column(d.xdot), column(d.y)), ca.vertcat(d.x, d.u))
    return ca.Function("J", [d.x, d.u, d.p], [ca.densify(J)])


@pytest.mark.parametrize("name", ROBOTS)
def test_unit_seeds_equal_casadi_automatic_jacobian(plants, name):
    plant = plants[name]
    fmu = _instance(plant, FRICTION)
    J = _casadi_jacobian(plant)
    p = _p(plant, FRICTION)
    rng = np.random.default_rng(12)
    for _ in range(5):
        x, u = _state(plant, rng)
        _set(fmu, plant, x, u)
        ref = np.array(J(x, u, p))
        got = _columns(fmu, plant)
        assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()
    fmu.terminate(); fmu.freeInstance()


@pytest.mark.parametrize("name", ROBOTS)
def test_dense_seed_equals_forward_mode_function(plants, name):
    """The previous implementation (one CasADi jtimes per call) gives the same numbers."""
    plant = plants[name]
    d = plant.defn
    _, fwd, _ = _continuous_functions(d, "t")
    fmu = _instance(plant, FRICTION)
    p = _p(plant, FRICTION)
    unknowns = [plant.vr[f"der({v.name})"] for v in d.states] + plant.vrs(d.outputs)
    knowns = plant.vrs(d.states) + plant.vrs(d.inputs)
    rng = np.random.default_rng(7)
    nx = d.x.numel()
    for _ in range(5):
        x, u = _state(plant, rng)
        _set(fmu, plant, x, u)
        seed = rng.standard_normal(nx + d.u.numel())
        ddx, ddy = fwd(x, u, p, seed[:nx], seed[nx:])
        ref = np.concatenate([np.array(ddx).ravel(), np.array(ddy).ravel()])
        got = np.array(fmu.getDirectionalDerivative(unknowns, knowns, list(seed)))
        assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()
    fmu.terminate(); fmu.freeInstance()


def test_unit_seeds_match_finite_differences_of_derivatives(plants):
    plant = plants["SphericalPendulumRobot"]
    d = plant.defn
    fmu = _instance(plant, FRICTION)
    x, u = _state(plant, np.random.default_rng(3))
    _set(fmu, plant, x, u)
    got = _columns(fmu, plant)[:d.x.numel(), :d.x.numel()]
    n = x.size
    buf = (ctypes.c_double * n)()

    def f(xx):
        fmu.setContinuousStates((ctypes.c_double * n)(*xx), n)
        fmu.getDerivatives(buf, n)
        return np.array(buf)

    h = 1e-6
    fd = np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(n)]).T
    assert np.abs(got - fd).max() <= 1e-6 * np.abs(fd).max()
    fmu.terminate(); fmu.freeInstance()


def test_cache_follows_state_input_parameter_and_fmu_state(plants):
    """Change one thing at a time; each answer must be the Jacobian of the current values."""
    plant = plants["SphericalPendulumRobot"]
    d = plant.defn
    J = _casadi_jacobian(plant)
    fmu = _instance(plant, FRICTION)
    p = _p(plant, FRICTION)
    rng = np.random.default_rng(5)
    x, u = _state(plant, rng)

    def check(x, u, p):
        ref = np.array(J(x, u, p))
        got = _columns(fmu, plant)
        assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()

    _set(fmu, plant, x, u)
    check(x, u, p)
    saved = fmu.getFMUstate()
    x2 = x.copy(); x2[3] += 0.2                    # a state
    _set(fmu, plant, x2, u)
    check(x2, u, p)
    u2 = u.copy(); u2[8] += 1.0                    # an input (the disturbance force)
    _set(fmu, plant, x2, u2)
    check(x2, u2, p)
    fmu.setFMUstate(saved)                         # back to the first state
    check(x, u, p)
    fmu.freeFMUstate(saved)
    fmu.terminate(); fmu.freeInstance()
    # a parameter, in initialization mode (x = x0(p), u = start values): same instance
    names = [v.name for v in d.parameters]
    fmu = FMU2Model(guid=plant.md.guid, unzipDirectory=plant.dir, instanceName="jac-p",
                    modelIdentifier=plant.md.modelExchange.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    x0 = np.concatenate([
        p[[names.index(f"q0[{i}]") for i in range(1, 10)]], p[[names.index(f"qd0[{i}]") for i in range(1, 10)]]])
    u0 = np.zeros(d.u.numel())
    fmu.setReal([plant.vr[k] for k in FRICTION], list(FRICTION.values()))
    check(x0, u0, p)
    p2 = p.copy(); p2[names.index("m[9]")] *= 2.0
    fmu.setReal([plant.vr["m[9]"]], [p2[names.index("m[9]")]])
    check(x0, u0, p2)
    fmu.freeInstance()


def test_unknown_lists_states_duplicates_and_a_rejected_list(plants):
    """Any list of unknowns gives the rows of the current Jacobian: states as unknowns (their
    derivative is the seed), a reversed list with duplicates, a list longer than the cache,
    lists alternating; a list rejected in its middle leaves no stale cache behind."""
    from fmpy.fmi1 import FMICallException

    plant = plants["SphericalPendulumRobot"]
    d = plant.defn
    fmu = _instance(plant, FRICTION)
    J = _casadi_jacobian(plant)
    x, u = _state(plant, np.random.default_rng(9))
    _set(fmu, plant, x, u)
    ref = np.array(J(x, u, _p(plant, FRICTION)))
    nx = d.x.numel()
    ders = [plant.vr[f"der({v.name})"] for v in d.states]
    states = plant.vrs(d.states)
    knowns = states + plant.vrs(d.inputs)
    rows_of = {vr: ("J", i) for i, vr in enumerate(ders + plant.vrs(d.outputs))}
    rows_of.update({vr: ("x", i) for i, vr in enumerate(states)})

    lists = [ders[::-1] + states[:3] + ders[:2],             # reversed, states, duplicates
             (ders + plant.vrs(d.outputs)) * 10,              # longer than the cached list
             [states[4], ders[12]]]
    for unknowns in lists + lists[::-1]:
        for k in (0, 4, 12, nx + 2, nx + 8):
            got = fmu.getDirectionalDerivative(unknowns, [knowns[k]], [1.0])
            exp = [ref[i, k] if kind == "J" else float(i == k) for kind, i in (rows_of[vr] for vr in unknowns)]
            assert np.abs(np.array(got) - exp).max() <= 1e-12 * np.abs(ref).max()
    bad = ders[:5] + [plant.vr["m[9]"]] + ders[5:]
    with pytest.raises(FMICallException):
        fmu.getDirectionalDerivative(bad, [knowns[3]], [1.0])
    # the list cached before the rejected one (whose classification overwrote the rows)
    got = fmu.getDirectionalDerivative(lists[0], [knowns[3]], [2.0])
    exp = [2.0 * (ref[i, 3] if kind == "J" else float(i == 3)) for kind, i in (rows_of[vr] for vr in lists[0])]
    assert np.abs(np.array(got) - exp).max() <= 1e-12 * np.abs(ref).max()
    fmu.freeInstance()


def test_known_lists_are_checked_until_cached_and_a_rejected_one_never_is(plants):
    """The kinds of the knowns are checked once per list (the same list again is only compared):
    a list with an output among its knowns is refused every time, also right after a good list
    was cached, and the cached good list still answers with the Jacobian's columns."""
    from fmpy.fmi1 import FMICallException

    plant = plants["SphericalPendulumRobot"]
    d = plant.defn
    fmu = _instance(plant, FRICTION)
    x, u = _state(plant, np.random.default_rng(4))
    _set(fmu, plant, x, u)
    ref = np.array(_casadi_jacobian(plant)(x, u, _p(plant, FRICTION)))
    nx = d.x.numel()
    ders = [plant.vr[f"der({v.name})"] for v in d.states]
    knowns = plant.vrs(d.states) + plant.vrs(d.inputs)
    good = [knowns[2], knowns[nx + 1]]
    bad = [knowns[2], plant.vrs(d.outputs)[0]]
    for _ in range(3):
        got = fmu.getDirectionalDerivative(ders, good, [0.5, 2.0])
        exp = 0.5 * ref[:nx, 2] + 2.0 * ref[:nx, nx + 1]
        assert np.abs(np.array(got) - exp).max() <= 1e-12 * np.abs(ref).max()
        with pytest.raises(FMICallException):
            fmu.getDirectionalDerivative(ders, bad, [0.5, 2.0])
    fmu.freeInstance()
