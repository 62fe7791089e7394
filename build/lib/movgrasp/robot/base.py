"""The Robot interface: what every backend (MuJoCo twin, Dynamixel hardware) promises.

The paper's robot (Sec. IV-A) is a 4-DoF arm with a 1-DoF gripper, one Dynamixel XM430
per joint, commanded at 10 Hz with joint-angle targets. A backend exposes exactly that.

Contract:

* **Features are known while disconnected.** :attr:`joint_names`, :attr:`joint_low`,
  :attr:`joint_high`, :attr:`observation_features` and :attr:`action_features` never touch
  the device, so a pipeline can build spaces, check a checkpoint's shapes or validate a
  config before any port is opened.
* **Units.** The joint vector is ``[j1, j2, j3, j4, gripper]``: j1..j4 in rad, the
  gripper as finger travel in m (``0`` = pads 40 mm apart, positive opens). The gripper
  *command* is the open/close target; the gripper *reading* is where the fingers are
  (while holding, the contact position).
* :meth:`connect` / :meth:`disconnect` are idempotent; :meth:`read_joints` and
  :meth:`send` raise :class:`~movgrasp.errors.HardwareError` while disconnected.
* :meth:`send` clips the command to ``[joint_low, joint_high]`` (and any backend-specific
  safety limit) and **returns the command actually sent**, so callers log what the
  servos received, not what they asked for. It does not block for the motion.
* Non-finite commands are refused with :class:`~movgrasp.errors.HardwareError`; nothing
  is sent.
* A robot is a context manager: ``with robot: ...`` connects and always disconnects.
"""

from __future__ import annotations

import abc
from typing import Any

import numpy as np

from movgrasp.errors import HardwareError

JOINT_NAMES = ("joint1", "joint2", "joint3", "joint4", "gripper")


class Robot(abc.ABC):
    """Abstract arm + gripper commanded by joint targets (see the module docstring)."""

    name: str = "robot"

    # --- known while disconnected ----------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        return JOINT_NAMES

    @property
    @abc.abstractmethod
    def joint_low(self) -> np.ndarray:
        """float32 [5] lower command limits (rad, rad, rad, rad, m)."""

    @property
    @abc.abstractmethod
    def joint_high(self) -> np.ndarray:
        """float32 [5] upper command limits."""

    @property
    def observation_features(self) -> dict[str, Any]:
        return {"joints": {"shape": (len(self.joint_names),), "dtype": "float32", "names": self.joint_names}}

    @property
    def action_features(self) -> dict[str, Any]:
        return {
            "command": {
                "shape": (len(self.joint_names),),
                "dtype": "float32",
                "names": self.joint_names,
                "low": self.joint_low.tolist(),
                "high": self.joint_high.tolist(),
            }
        }

    # --- connection ---------------------------------------------------------------
    @property
    @abc.abstractmethod
    def is_connected(self) -> bool: ...

    @abc.abstractmethod
    def connect(self) -> None: ...

    @abc.abstractmethod
    def disconnect(self) -> None: ...

    def __enter__(self) -> "Robot":
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()

    # --- I/O ----------------------------------------------------------------------
    @abc.abstractmethod
    def read_joints(self) -> np.ndarray:
        """float32 [5] measured joints (j1..j4 rad, gripper finger travel m)."""

    @abc.abstractmethod
    def _write(self, command: np.ndarray) -> None:
        """Send an already clipped, finite float32 [5] command to the device."""

    def clip(self, command: np.ndarray) -> np.ndarray:
        """The command as it would be sent: float32, clipped to the limits."""
        cmd = np.asarray(command, dtype=np.float64).reshape(-1)
        if cmd.shape != (len(self.joint_names),):
            raise HardwareError(f"{self.name}: a command has {len(self.joint_names)} entries {self.joint_names}, got shape {cmd.shape}")
        if not np.all(np.isfinite(cmd)):
            raise HardwareError(f"{self.name}: refusing a non-finite command {cmd.tolist()}")
        return np.clip(cmd, self.joint_low, self.joint_high).astype(np.float32)

    def send(self, command: np.ndarray) -> np.ndarray:
        """Clip and send ``command``; return the float32 [5] command actually sent."""
        if not self.is_connected:
            raise HardwareError(f"{self.name}: not connected; call connect() first")
        sent = self.clip(command)
        self._write(sent)
        return sent
