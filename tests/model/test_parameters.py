"""Parameter sets: provenance, the URDF-to-DH transform, and clear errors for bad values."""

import math
import tomllib

import casadi as ca
import numpy as np
import pytest

from sip_physics import kinematics as kin
from sip_physics.parameters import (DATA_DIR, URDF_BASE_TO_DH0_Z, URDF_TO_DH, check_params,
                                        flatten, inertia_to_matrix, load_parameter_set,
                                        parameter_layout, unflatten)


def test_every_value_has_a_source(pset):
    doc = tomllib.loads((DATA_DIR / "default.toml").read_text())
    tables = [v for k, v in doc.items() if isinstance(v, dict) and "value" in v]
    tables += [v for body in doc["body"].values() for v in body.values()]
    tables += list(doc["limits"].values())
    assert tables and all(t.get("source") for t in tables)
    assert {f"body.{k}" for k in range(1, 10)} <= set(pset.sources)


def test_table_a2_and_a1_values(pset):
    P = pset.params
    assert P.d == [0.4, 0.39, 0.078, 0.157, 0.285]
    assert (P.m[6], P.m[7], P.m[8]) == (1.560194, 0.222714, 0.186075)
    assert P.inertia[8][2] == pytest.approx(80.024782e-6)
    np.testing.assert_allclose(np.degrees(pset.qd_limit), [112.5] * 4 + [180, 112.5, 112.5])
    np.testing.assert_allclose(pset.tau_limit, [200, 200, 100, 100, 100, 30, 30])
    assert pset.params.g == 9.81


def _rot(axis, angle):
    axis = np.asarray(axis, float)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _urdf_link_poses(q, urdf):
    """World poses (DH frame 0 coordinates) of URDF links 1..6 by the URDF's own joint data."""
    T = np.eye(4)
    T[2, 3] = -URDF_BASE_TO_DH0_Z
    poses = []
    for k in range(6):
        A = np.eye(4); A[:3, 3] = urdf["joints"]["origin"][k]
        B = np.eye(4); B[:3, :3] = _rot(urdf["joints"]["axis"][k], q[k])
        T = T @ A @ B
        poses.append(T.copy())
    return poses


def test_urdf_chain_equals_dh_chain_with_fixed_link_transforms():
    """q_urdf = q_dh: URDF link k = DH frame k times the fixed transform URDF_TO_DH[k]."""
    urdf = tomllib.loads((DATA_DIR / "lwr4plus_urdf.toml").read_text())
    d = [0.4, 0.39, 0.078, 0.157, 0.285]
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = rng.uniform(-2.5, 2.5, 7)
        dh = [np.array(ca.evalf(T)) for T in kin.robot_frames(q, d)]
        for k, T_urdf in enumerate(_urdf_link_poses(q, urdf), start=1):
            deg, off = URDF_TO_DH[k]
            X = np.eye(4); X[:3, :3] = _rot([1, 0, 0], math.radians(deg)); X[:3, 3] = off
            np.testing.assert_allclose(dh[k - 1] @ X, T_urdf, atol=1e-12)


def test_urdf_inertias_are_physical():
    urdf = tomllib.loads((DATA_DIR / "lwr4plus_urdf.toml").read_text())
    for k in range(1, 7):
        link = urdf["link"][str(k)]
        ev = np.linalg.eigvalsh(inertia_to_matrix(link["inertia"]))
        assert ev.min() > 0
        assert ev[0] + ev[1] >= ev[2]  # triangle inequality of principal moments
        radius = math.sqrt(ev.max() / link["mass"])
        assert 0.02 < radius < 0.1, f"link {k}: radius of gyration {radius:.3f} m"


def test_flat_layout_round_trip(pset):
    flat = flatten(pset.params)
    assert len(flat) == len(parameter_layout())
    assert flatten(unflatten(flat)) == flat
    names = [n for n, _, _ in parameter_layout()]
    assert names[:3] == ["g", "d[1]", "d[2]"] and "com[9,3]" in names and "I[7,4]" in names


def test_hash_is_stable_and_sensitive(pset):
    again = load_parameter_set()
    assert again.hash() == pset.hash()
    again.params.m[8] *= 1.01
    assert again.hash() != pset.hash()


def _bad(pset, mutate):
    P = unflatten(flatten(pset.params))
    mutate(P)
    with pytest.raises(ValueError) as err:
        check_params(P)
    return str(err.value)


def test_bad_parameters_are_named(pset):
    assert "m[3]" in _bad(pset, lambda P: P.m.__setitem__(2, -1.0)) and "-1" in _bad(pset, lambda P: P.m.__setitem__(2, -1.0))
    assert "I[8," in _bad(pset, lambda P: P.inertia.__setitem__(7, [1e-4, -1e-4, 1e-4, 0, 0, 0]))
    assert "I[9," in _bad(pset, lambda P: P.inertia.__setitem__(8, [1e-4, 1e-4, 5e-4, 0, 0, 0]))  # triangle
    assert "d[4]" in _bad(pset, lambda P: P.d.__setitem__(3, 0.0))
    assert "K[2]" in _bad(pset, lambda P: P.K.__setitem__(1, 0.0))
    assert "fc[9]" in _bad(pset, lambda P: P.fc.__setitem__(8, -0.1))
    assert "not finite" in _bad(pset, lambda P: P.d.__setitem__(0, float("nan")))


def test_bad_file_names_file_and_key(tmp_path):
    text = (DATA_DIR / "default.toml").read_text().replace('mass = { value = 0.222714', 'mass = { value = -0.2')
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    (tmp_path / "lwr4plus_urdf.toml").write_text((DATA_DIR / "lwr4plus_urdf.toml").read_text())
    with pytest.raises(ValueError, match=r"bad\.toml.*m\[8\]"):
        load_parameter_set(bad)
    bad.write_text(text.replace('d = { value = [0.4, 0.39, 0.078, 0.157, 0.285]', 'd = { value = [0.4, 0.39]'))
    with pytest.raises(ValueError, match=r"bad\.toml.*'d'.*5 numbers"):
        load_parameter_set(bad)
