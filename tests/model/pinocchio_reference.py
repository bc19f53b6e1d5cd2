"""An independent Pinocchio model of the 9-DOF chain, built from the raw link data.

Robot links 1-6: joint origins, axes and inertials exactly as in the public URDF (URDF link
frames, not our DH frames). Links 7-9: thesis Table A.2 placed with Pinocchio's own SE3
algebra following Tables 2.2/2.3. Nothing here uses sip_physics's kinematics or matrices.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pinocchio as pin

DATA = Path(__file__).resolve().parents[2] / "sip_physics" / "data"


def _inertia(v):
    xx, yy, zz, xy, xz, yz = v
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _se3(R=np.eye(3), p=(0.0, 0.0, 0.0)):
    return pin.SE3(np.asarray(R, float), np.asarray(p, float))


def _rx(a):
    return pin.utils.rotate("x", a)


def _rz(a):
    return pin.utils.rotate("z", a)


def build(default_toml: Path = DATA / "default.toml") -> tuple[pin.Model, int]:
    """Return (model, rod_end_frame_id). Universe = DH frame 0 = URDF base raised 0.3105 m."""
    doc = tomllib.loads(default_toml.read_text())
    urdf = tomllib.loads((DATA / doc["robot_links"]["file"]).read_text())
    d1, d2, d3, d4, d5 = doc["d"]["value"]
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -doc["g"]["value"]])

    parent = 0
    placement = _se3(p=(0.0, 0.0, -0.3105))  # URDF base frame seen from DH frame 0
    for k in range(7):
        origin = urdf["joints"]["origin"][k]
        axis = np.array(urdf["joints"]["axis"][k], float)
        placement = placement * _se3(p=origin)
        jm = pin.JointModelRZ() if np.allclose(axis, [0, 0, 1]) else pin.JointModelRevoluteUnaligned(axis)
        jid = model.addJoint(parent, jm, placement, f"joint{k+1}")
        if k < 6:
            link = urdf["link"][str(k + 1)]
            model.appendBodyToJoint(jid, pin.Inertia(link["mass"], np.array(link["com"]), _inertia(link["inertia"])), _se3())
        parent, placement = jid, _se3()
    # URDF link 7 frame = flange = DH frame 7 moved by d3 along z7 (Table 2.2 row t).
    dh7_in_j7 = _se3(p=(0.0, 0.0, -d3))
    b7 = doc["body"]["7"]
    model.appendBodyToJoint(parent, pin.Inertia(b7["mass"]["value"], np.array(b7["com"]["value"]),
                                                _inertia(b7["inertia"]["value"])), dh7_in_j7)
    # Joint 8 turns about z_t (the flange frame); DH frame 8 = Rz(q8) Tz(d4) Rx(pi/2).
    j8 = model.addJoint(parent, pin.JointModelRZ(), _se3(), "joint8")
    dh8_in_j8 = _se3(p=(0.0, 0.0, d4)) * _se3(R=_rx(np.pi / 2))
    b8 = doc["body"]["8"]
    model.appendBodyToJoint(j8, pin.Inertia(b8["mass"]["value"], np.array(b8["com"]["value"]),
                                            _inertia(b8["inertia"]["value"])), dh8_in_j8)
    # Joint 9 turns about z8 with offset -pi/2; DH frame 9 = Rz(q9 - pi/2) Rx(pi/2).
    j9 = model.addJoint(j8, pin.JointModelRZ(), dh8_in_j8 * _se3(R=_rz(-np.pi / 2)), "joint9")
    dh9_in_j9 = _se3(R=_rx(np.pi / 2))
    b9 = doc["body"]["9"]
    model.appendBodyToJoint(j9, pin.Inertia(b9["mass"]["value"], np.array(b9["com"]["value"]),
                                            _inertia(b9["inertia"]["value"])), dh9_in_j9)
    end = model.addFrame(pin.Frame("rod_end", j9, 0, dh9_in_j9 * _se3(p=(0.0, 0.0, d5)), pin.FrameType.OP_FRAME))
    return model, end
