"""MuJoCo backend of the Robot interface: the twin's OpenManipulator-X.

Commands go to the five position servos of ``open_manipulator_x.xml`` (class ``xm430``);
limits are read from the model's actuator control ranges, never repeated here.
"""

from __future__ import annotations

import mujoco
import numpy as np

from movgrasp.errors import HardwareError
from movgrasp.robot.base import JOINT_NAMES, Robot

GRIPPER_JOINT = "gripper_left"


class MujocoRobot(Robot):
    """The arm inside a compiled scene (``model``, ``data`` owned by the env)."""

    name = "mujoco"

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.model = model
        self.data = data
        self._act = np.array([model.actuator(n).id for n in JOINT_NAMES])
        joints = ("joint1", "joint2", "joint3", "joint4", GRIPPER_JOINT)
        self._qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in joints])
        self._dadr = np.array([model.jnt_dofadr[model.joint(j).id] for j in joints])
        self._low = model.actuator_ctrlrange[self._act, 0].astype(np.float32)
        self._high = model.actuator_ctrlrange[self._act, 1].astype(np.float32)
        self._kp = model.actuator_gainprm[self._act, 0].copy()
        self._connected = True
        self._scratch = mujoco.MjData(model)

    @property
    def joint_low(self) -> np.ndarray:
        return self._low.copy()

    @property
    def joint_high(self) -> np.ndarray:
        return self._high.copy()

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        self._connected = True

    def disconnect(self) -> None:
        self._connected = False

    def read_joints(self) -> np.ndarray:
        if not self._connected:
            raise HardwareError(f"{self.name}: not connected; call connect() first")
        return self.data.qpos[self._qadr].astype(np.float32)

    def read_velocities(self) -> np.ndarray:
        return self.data.qvel[self._dadr].astype(np.float32)

    def _write(self, command: np.ndarray) -> None:
        self.data.ctrl[self._act] = command

    @property
    def qpos_address(self) -> np.ndarray:
        return self._qadr.copy()

    def static_sag(self, q_arm: np.ndarray) -> np.ndarray:
        """Joint error (rad, joints 1-4) the servos settle at under gravity in pose ``q_arm``:
        gravity torque / servo stiffness. A ground-truth model of what an encoder shows."""
        s = self._scratch
        s.qpos[:] = self.data.qpos
        s.qpos[self._qadr[:4]] = q_arm
        s.qvel[:] = 0
        mujoco.mj_kinematics(self.model, s)
        mujoco.mj_comPos(self.model, s)
        bias = np.zeros(self.model.nv)
        mujoco.mj_rne(self.model, s, 0, bias)
        return bias[self._dadr[:4]] / self._kp[:4]
