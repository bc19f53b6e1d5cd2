"""The parameter defaults of modelica/SIPCosim equal the project's data, read from both sides.

The .mo values are read through pymoca (continuous models: translated; sampled blocks: parsed
and flattened), the TOML files with tomllib, the sampled blocks' Python defaults from
pyfmu_controllers. The link records must hold the TOML numbers exactly (no rounding), and their
DH-frame values must equal sip_physics.parameters' transform of them.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from sip_plants import from_modelica as fm
from sip_physics import kinematics as kin
from sip_physics.parameters import DATA_DIR, URDF_TO_DH

PLANTS = list(fm.MODELS)  # the FMU plants (the experiment plant: its own test below)


@pytest.fixture(scope="module")
def values(pymoca_models):
    return {name: m if isinstance(m, Exception) else fm.parameter_values(m, name) for name, m in pymoca_models.items()}


@pytest.fixture(scope="module")
def toml():
    with open(DATA_DIR / "default.toml", "rb") as f:
        doc = tomllib.load(f)
    with open(DATA_DIR / doc["robot_links"]["file"], "rb") as f:
        urdf = tomllib.load(f)
    return doc, urdf


def _get(values, name):
    if isinstance(values[name], Exception):
        pytest.fail(f"pymoca: {values[name]}")
    return values[name]


def _vector(v, name, n):
    return [v[f"{name}[{k}]"] for k in range(1, n + 1)]


@pytest.mark.parametrize("name", PLANTS)
def test_link_records_hold_the_toml_values_exactly(values, toml, name):
    v = _get(values, name)
    doc, urdf = toml
    bodies = (8, 9) if name == "SphericalPendulumCartesian" else range(1, 10)
    for k in bodies:
        rec = f"link{k}"
        if k <= 6:
            link = urdf["link"][str(k)]
            mass, com, inertia = link["mass"], link["com"], link["inertia"]
            deg, origin = URDF_TO_DH[k]
        else:
            body = doc["body"][str(k)]
            mass, com, inertia = (body[key]["value"] for key in ("mass", "com", "inertia"))
            deg, origin = 0.0, (0.0, 0.0, 0.0)
        assert v[f"{rec}.mass"] == mass
        assert _vector(v, f"{rec}.com", 3) == com
        assert _vector(v, f"{rec}.inertia", 6) == inertia
        assert v[f"{rec}.rotX"] == math.radians(deg)
        assert _vector(v, f"{rec}.origin", 3) == list(origin)


@pytest.mark.parametrize("name", PLANTS)
def test_dh_frame_values_equal_the_python_transform(values, pset, name):
    v = _get(values, name)
    P = pset.params
    bodies = (8, 9) if name == "SphericalPendulumCartesian" else range(1, 10)
    for k in bodies:
        np.testing.assert_allclose(_vector(v, f"link{k}.comDH", 3), P.com[k - 1], rtol=1e-15, atol=1e-17)
        np.testing.assert_allclose(_vector(v, f"link{k}.inertiaDH", 6), P.inertia[k - 1], rtol=1e-15, atol=1e-18)


@pytest.mark.parametrize("name", PLANTS)
def test_scalar_and_vector_parameters_equal_the_toml(values, toml, name):
    v = _get(values, name)
    doc, _ = toml
    assert v["g"] == doc["g"]["value"]
    assert _vector(v, "d", 5) == doc["d"]["value"]
    for key, n in (("fv", 9), ("fc", 9), ("q0", 9), ("qd0", 9)):
        assert _vector(v, key, n) == doc[key]["value"], key
    assert v["fc_eps"] == doc["fc_eps"]["value"]
    if name == "SphericalPendulumRobotElastic":
        assert _vector(v, "K", 7) == doc["K"]["value"]
        assert _vector(v, "B", 7) == doc["B"]["value"]
        assert _vector(v, "K_tau", 7) == [0.0] * 7 and _vector(v, "D_tau", 7) == [0.0] * 7
    if name == "SphericalPendulumCartesian":
        r0 = np.array(ca.evalf(kin.tool_position(doc["q0"]["value"][:7], doc["d"]["value"]))).ravel()
        np.testing.assert_allclose(_vector(v, "r0", 3), r0, rtol=0, atol=1e-15)


# --- sampled blocks: parsed and flattened by pymoca, defaults against pyfmu_controllers -------------

def _flat_class(class_name):
    from pymoca import ast, parser
    from pymoca.tree import flatten

    tree = None
    for f in sorted((fm.modelica_dir() / "SIPCosim").rglob("*.mo")):
        parsed = parser.parse(f.read_text(encoding="utf-8"))
        if tree is None:
            tree = parsed
        else:
            tree.extend(parsed)
    return flatten(tree, ast.ComponentRef.from_string(class_name)).classes[class_name]


def _literal(node):
    from pymoca import ast

    if isinstance(node, ast.Primary):
        return float(node.value)
    if isinstance(node, ast.Array):
        return [_literal(e) for e in node.values]
    if isinstance(node, ast.Expression) and node.operator == "-" and len(node.operands) == 1:
        return -_literal(node.operands[0])
    raise TypeError(f"not a literal: {node!r}")


@pytest.mark.parametrize("block", ["Sensors", "Disturbance"])
def test_sampled_block_defaults_equal_the_python_laws(block):
    from pyfmu_controllers.disturbance import disturbance_law
    from pyfmu_controllers.sensors import sensor_law

    law = {"Sensors": sensor_law, "Disturbance": disturbance_law}[block]()
    cls = _flat_class(f"SIPCosim.Blocks.{block}")
    mo = {}
    for name, sym in cls.symbols.items():
        if "parameter" in sym.prefixes and not sym.final and sym.visibility != "protected":
            val = _literal(sym.value)
            if isinstance(val, list):
                mo |= {f"{name}[{k}]": x for k, x in enumerate(val, 1)}
            else:
                mo[name] = val
    py = {v.name: v.start for v in law.parameters} | {"Ts": law.Ts}
    assert mo == py
    io = {n for n, s in cls.symbols.items() if {"input", "output"} & set(s.prefixes)}
    assert io == {v.name.split("[")[0] for v in law.inputs + law.outputs}


def test_experiment_plant_has_the_scenarios_torque_loop_and_friction(values):
    """Examples.ElasticExperimentPlant = the elastic plant with the plant parameters of the
    scenario thesis-experiment-friction (as loaded: its system, parameter sets and overlays);
    everything else at the defaults."""
    from .test_translation import experiment_plant_parameters

    v = _get(values, "ElasticExperimentPlant")
    base = _get(values, "SphericalPendulumRobotElastic")
    changed = set()
    for key, (rng, vals) in experiment_plant_parameters().items():
        lo, hi = (int(x) for x in rng.split(".."))
        for i, val in zip(range(lo, hi + 1), vals):
            assert v[f"{key}[{i}]"] == val, f"{key}[{i}]"
            changed.add(f"{key}[{i}]")
    assert {n: x for n, x in v.items() if n not in changed} == {n: x for n, x in base.items() if n not in changed}
    assert v["fc[1]"] == 0.0 and v["K_tau[1]"] == 10.0
