"""Analytic kinematics of the OpenManipulator-X with the gripper pointing down.

Dimensions are those of ``movgrasp/world/assets/open_manipulator_x.xml`` (ROBOTIS URDF); a test checks
:func:`forward` against MuJoCo. World frame as in the scene: the joint-1 axis is the z
axis, joint 1 = 0 faces +y. In the arm's vertical plane (r radial, z up) the shoulder
(joint 2) sits at (0, 0.0765); a positive pitch joint tilts the next link down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SHOULDER_Z = 0.017 + 0.0595  # joint-2 height above the base (m)
LINK2 = (0.024, 0.128)  # joint 2 -> joint 3 in the link frame at zero pitch (forward, up)
LINK3 = 0.124  # joint 3 -> joint 4
TOOL = 0.112  # joint 4 -> point between the pads (site "ee")
JOINT_LOW = np.array([-math.pi, -1.5, -1.5, -1.7])
JOINT_HIGH = np.array([math.pi, 1.5, 1.4, 1.97])

_L2 = math.hypot(*LINK2)
_PSI2_0 = math.atan2(LINK2[1], LINK2[0])  # elevation of link 2 at joint2 = 0


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray  # joints 1-4 (rad), clipped to the limits
    reachable: bool  # False when the target was out of reach or a joint hit its limit


def forward(q: np.ndarray, tool: float = TOOL) -> np.ndarray:
    """Position (world, m) of the tool point for joints ``q[:4]``."""
    q1, q2, q3, q4 = (float(v) for v in q[:4])
    r = LINK2[0] * math.cos(q2) + LINK2[1] * math.sin(q2)
    z = SHOULDER_Z - LINK2[0] * math.sin(q2) + LINK2[1] * math.cos(q2)
    r += LINK3 * math.cos(q2 + q3)
    z -= LINK3 * math.sin(q2 + q3)
    r += tool * math.cos(q2 + q3 + q4)
    z -= tool * math.sin(q2 + q3 + q4)
    # joint 1 = 0 faces +y; positive joint 1 turns toward -x.
    return np.array([-r * math.sin(q1), r * math.cos(q1), z])


def inverse_down(target: np.ndarray, pitch: float = math.pi / 2, tool: float = TOOL) -> IKResult:
    """Joints that put the tool point at ``target`` with the tool axis pitched ``pitch``
    below horizontal (pi/2 = pointing straight down). Elbow up."""
    x, y, z = (float(v) for v in target[:3])
    q1 = math.atan2(-x, y)
    r = math.hypot(x, y)
    # Wrist (joint 4) position in the arm plane, relative to the shoulder.
    wr = r - tool * math.cos(pitch)
    wz = z + tool * math.sin(pitch) - SHOULDER_Z
    d = math.hypot(wr, wz)
    reachable = True
    d_max = _L2 + LINK3 - 1e-4
    if d > d_max:
        wr, wz = wr * d_max / d, wz * d_max / d
        d = d_max
        reachable = False
    c = (d * d - _L2 * _L2 - LINK3 * LINK3) / (2 * _L2 * LINK3)
    c = max(-1.0, min(1.0, c))
    delta = -math.acos(c)  # angle from link 2 to link 3 (elbow up: link 3 turns down)
    psi2 = math.atan2(wz, wr) - math.atan2(LINK3 * math.sin(delta), _L2 + LINK3 * math.cos(delta))
    q2 = _PSI2_0 - psi2
    psi3 = psi2 + delta
    q3 = -psi3 - q2
    q4 = pitch - q2 - q3
    q = np.array([q1, q2, q3, q4])
    clipped = np.clip(q, JOINT_LOW, JOINT_HIGH)
    if np.any(np.abs(clipped - q) > 1e-9):
        reachable = False
    return IKResult(clipped, reachable)
