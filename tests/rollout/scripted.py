"""Scripted policy-like controllers for the rollout tests (picklable: module level).

Each one fails (or succeeds) in a known way, so the failure labels can be checked on
real MuJoCo trials. They read the simulator's state through the loop's ``observe_info``
hook, like the ideal controller, and never look at the camera.
"""

from __future__ import annotations

import numpy as np

from movgrasp.rollout.policy_sources import IdealPolicy
from movgrasp.robot.kinematics import inverse_down

OPEN, CLOSED = 0.0175, -0.010


class HoldHome:
    """Never moves: commands the posture it started in, gripper open (-> no_reach)."""

    def reset(self, batch_size=1):
        self.home = None
        self.n = batch_size

    def step(self, image, joints):
        joints = np.asarray(joints, dtype=np.float32)
        if self.home is None:
            self.home = joints.copy()
        return self.home.copy()


class Constant:
    """Commands ``command`` at every step (clipping tests)."""

    def __init__(self, command):
        self.command = np.asarray(command, dtype=np.float32)

    def reset(self, batch_size=1):
        self.n = batch_size

    def step(self, image, joints):
        joints = np.asarray(joints)
        return np.broadcast_to(self.command, joints.shape).astype(np.float32).copy()


class NaNAt:
    """Holds home, then returns NaN from step ``at`` (-> nan_action)."""

    def __init__(self, at: int):
        self.at = at

    def reset(self, batch_size=1):
        self.t = 0
        self.hold = HoldHome()
        self.hold.reset(batch_size)

    def step(self, image, joints):
        out = self.hold.step(image, joints)
        self.t += 1
        if self.t > self.at:
            out = np.full_like(out, np.nan)
        return out


class WaitAndClose:
    """Waits beside the lane at belt height and closes when the object is ``close_offset``
    metres past the fingertips along the belt (negative: still upstream), then lifts
    (unless ``lift=False``).

    ``side`` shifts the fingertips across the belt, so the open pads clear the object
    (an early or late close then touches nothing). ``side=0`` with ``closed=True``
    waits in the object's path with the gripper shut (-> knocked).
    """

    def __init__(self, close_offset: float = 0.0, side: float = 0.035, z: float = 0.03, wait_x: float = -0.02,
                 closed: bool = False, lift: bool = True):
        self.close_offset, self.side, self.z, self.wait_x, self.closed = close_offset, side, z, wait_x, closed
        self.lift_after = lift

    def reset(self, batch_size=1):
        self.state = ["wait"] * batch_size
        self.lift = [0] * batch_size

    def observe_info(self, infos):
        self.infos = infos

    def _one(self, i, info):
        obj = np.asarray(info["object_pos"])
        ee = np.asarray(info["ee_pos"])
        y = float(info["lane_y"]) + self.side
        if self.state[i] == "wait" and not self.closed and obj[0] - ee[0] >= self.close_offset:
            self.state[i] = "closed"
        if self.state[i] == "closed" and self.lift_after:
            self.lift[i] += 1
        z = self.z + min(self.lift[i], 5) * 0.02
        q = inverse_down(np.array([self.wait_x, y, z])).q
        grip = CLOSED if (self.closed or self.state[i] == "closed") else OPEN
        return np.append(q, grip).astype(np.float32)

    def step(self, image, joints):
        batched = np.asarray(joints).ndim == 2
        out = np.stack([self._one(i, info) for i, info in enumerate(self.infos)])
        return out if batched else out[0]


class IdealThenOpen(IdealPolicy):
    """The ideal controller, but the gripper opens once the object is lifted (-> dropped)."""

    def __init__(self, open_height: float = 0.04):
        super().__init__()
        self.open_height = open_height

    def step(self, image, joints):
        out = np.array(super().step(image, joints), dtype=np.float32)
        rows = out.reshape(len(self.controllers), -1)
        for i, info in enumerate(self.infos):
            if info["object_height"] > self.open_height or getattr(self, "_opened", set()) & {i}:
                self._opened = getattr(self, "_opened", set()) | {i}
                rows[i, 4] = OPEN
        return out

    def reset(self, batch_size=1):
        super().reset(batch_size)
        self._opened = set()
