"""The space a model reads its arm state in and predicts its command in (``models.<name>.action_space``).

``joint`` (the paper): joints j1..j4 in radians and the gripper, as logged and as sent.
``tool`` (this project's option): the tool point between the pads (x, y, z in the world
frame, metres), the tool's pitch below horizontal (j2 + j3 + j4, radians) and the gripper.
The arm has four joints, so position and pitch fix them (elbow up): forward kinematics
turns logged joints into tool poses, and the inverse kinematics turns a predicted pose back
into the joint command the servos receive. The map is the arm's own geometry
(:mod:`movgrasp.robot.kinematics`), not learned.

Why: the camera looks down on the belt, so the object's image position is close to an
affine function of its position on the belt, and a hand that tracks it moves along x at the
belt's speed on every lane. In joint space the same motion is a different nonlinear curve
per lane and position, which the policy must fit from three demonstrations.
"""

from __future__ import annotations

import numpy as np

from movgrasp.robot.kinematics import forward, inverse_down

#: ``action_space`` values: the paper's joint angles, or the tool point's pose.
ACTION_SPACES = ("joint", "tool")


def tool_from_joints(joints: np.ndarray) -> np.ndarray:
    """[..., 5] joints (j1..j4 rad, gripper) -> [..., 5] tool poses (x, y, z m, pitch rad, gripper)."""
    q = np.asarray(joints, dtype=np.float64)
    flat = q.reshape(-1, q.shape[-1])
    out = np.empty_like(flat)
    for i, row in enumerate(flat):
        out[i, :3] = forward(row)
        out[i, 3] = row[1] + row[2] + row[3]
        out[i, 4:] = row[4:]
    return out.reshape(q.shape)


def joints_from_tool(poses: np.ndarray) -> np.ndarray:
    """[..., 5] tool poses -> [..., 5] joints (inverse kinematics, elbow up, clipped to the joint limits)."""
    p = np.asarray(poses, dtype=np.float64)
    flat = p.reshape(-1, p.shape[-1])
    out = np.empty_like(flat)
    for i, row in enumerate(flat):
        out[i, :4] = inverse_down(row[:3], pitch=float(row[3])).q
        out[i, 4:] = row[4:]
    return out.reshape(p.shape)


__all__ = ["ACTION_SPACES", "joints_from_tool", "tool_from_joints"]
