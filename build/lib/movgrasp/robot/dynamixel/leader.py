"""The leader arm of leader-follower teaching: Dynamixel servos moved by hand (paper Sec. IV-A).

Torque off, read only: one Sync Read of Present Position per step, in the twin's
units through the arm's calibration file. The recording loop that mirrors it onto the
follower is :mod:`movgrasp.teleop.leader_follower`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from movgrasp.errors import ConfigError, HardwareError
from movgrasp.robot.dynamixel.bus import BusConfig, DynamixelBus
from movgrasp.robot.dynamixel.calibration import JOINT_NAMES, CalibratedArm, Calibration
from movgrasp.robot.dynamixel.tables import TorqueEnable


@dataclass
class LeaderConfig:
    """The leader arm (conf/robot/hardware.yaml: ``leader``)."""

    bus: BusConfig = field(default_factory=lambda: BusConfig(port="/dev/ttyUSB1", ids=(1, 2, 3, 4, 5), name="leader"))
    calibration: str = "calibration/leader.json"
    dry_run: bool = False   # never write, not even torque off (the leader must already be limp)

    def __post_init__(self) -> None:
        if isinstance(self.bus, dict):
            self.bus = BusConfig(**self.bus)
        if len(self.bus.ids) != len(JOINT_NAMES):
            raise ConfigError(f"{self.bus.name}.ids must list {len(JOINT_NAMES)} servos, got {list(self.bus.ids)}")


class DynamixelLeader(CalibratedArm):
    """The hand-moved arm: torque off, one Sync Read per step, joints in the twin's units."""

    joint_names = JOINT_NAMES

    def __init__(self, config: LeaderConfig, bus: DynamixelBus | None = None) -> None:
        self.config = config
        self.bus = bus if bus is not None else DynamixelBus(config.bus)
        self._calibration: Calibration | None = None


    @property
    def is_connected(self) -> bool:
        return self.bus.is_connected

    def connect(self) -> None:
        calibration = self.calibration
        self.bus.connect()
        try:
            if self.config.dry_run:
                on = [i for i in self.bus.ids if self.bus.read("torque_enable", i) != TorqueEnable.OFF]
                if on:
                    raise HardwareError(
                        f"{self.config.bus.name} bus {self.config.bus.port}: torque is on for servo IDs {on} and "
                        "dry-run never writes: power-cycle the leader arm so it can be moved by hand"
                    )
            else:
                self.bus.write_all("torque_enable", [int(TorqueEnable.OFF)] * len(self.bus.ids))
            calibration.to_units(self.bus.sync_read("present_position"))
        except BaseException:
            self.bus.close()
            raise

    def read(self) -> np.ndarray:
        """Leader joints, float32 [5]."""
        return self.calibration.to_units(self.bus.sync_read("present_position"))

    def disconnect(self) -> None:
        self.bus.close()
