"""The OpenManipulator-X follower arm on Dynamixel XM430-W350 servos (paper Sec. IV-A).

Per control step: one Sync Read of Present Position (132) for all five joints in
:meth:`DynamixelFollower.observe`, one Sync Write of Goal Position (116) in
:meth:`DynamixelFollower.send`.

Safety, in the order it acts:

* ``send`` clips every command to the calibrated limits, then to ``max_step`` (the
  largest change per step, per joint) from the previous goal, and returns the command
  actually sent.
* The 10 Hz targets are interpolated by the servos: the time-based profile (Drive
  Mode bit 2) with Profile Velocity = one control period makes every joint travel
  to its new goal in exactly one period (the counterpart of EIPL's 10 Hz -> 50 Hz
  linear interpolation), with Profile Acceleration ms of ramp at both ends. When no
  new goal comes, the joints stop at the last one.
* :meth:`hold` writes the present position as the goal (the loop's watchdog uses it
  when a step overran its period).
* Torque is switched off by :meth:`disconnect`, on any bus or camera error inside
  ``observe``/``send``, when the interpreter exits (``atexit``), and -- through the
  ``with`` block or the caller's ``finally`` -- on exceptions, Ctrl-C and (inside
  :func:`movgrasp.robot.realtime.sigterm_exits`) SIGTERM. While torque is being
  switched off a second Ctrl-C or a SIGTERM is deferred
  (:func:`movgrasp.robot.realtime.deferred_signals`).
* ``dry_run``: connect, read and clip as usual, but never write a byte to the servos
  (torque stays as it is; ``send`` returns what it would have sent).
"""

from __future__ import annotations

import atexit
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from movgrasp.errors import ConfigError, HardwareError
from movgrasp.robot.base import Robot
from movgrasp.robot.dynamixel.bus import BusConfig, DynamixelBus
from movgrasp.robot.dynamixel.calibration import JOINT_NAMES, CalibratedArm, Calibration
from movgrasp.robot.dynamixel.tables import (
    CURRENT_UNIT_MA,
    DriveMode,
    OperatingMode,
    TorqueEnable,
    describe_hardware_error,
)
from movgrasp.robot.realtime import deferred_signals


@dataclass
class FollowerConfig:
    """The follower arm (conf/robot/hardware.yaml: ``follower``)."""

    bus: BusConfig = field(default_factory=BusConfig)
    calibration: str = "calibration/follower.json"  # written by `python -m movgrasp.robot.dynamixel.calibrate`
    # Operating Mode (11) per joint: 3 = position for j1..j4; 5 = current-based position
    # for the gripper, so squeezing an object is limited by goal_current_ma, not an overload.
    operating_modes: tuple[int, ...] = (3, 3, 3, 3, 5)
    goal_current_ma: float = 300.0        # Goal Current (102) of current-based position joints
    period_s: float = 0.1                 # control period; also the servo profile time (10 Hz, paper)
    profile_acceleration_ms: int = 20     # ramp at each end of the 1-period profile (<= period/2)
    # Largest change of the command per step (j1..j4 rad, gripper m). The XM430 runs at up to
    # 4.8 rad/s (0.48 rad/step); 0.25 rad/step keeps a wrong command from slamming the arm.
    max_step: tuple[float, ...] = (0.25, 0.25, 0.25, 0.25, 0.01)
    # At connect the arm must be inside its calibrated limits up to this much (rad or m);
    # further out means the calibration file does not belong to this arm.
    range_tolerance: tuple[float, ...] = (0.2, 0.2, 0.2, 0.2, 0.01)
    write_servo_limits: bool = True       # also store the limits in Min/Max Position Limit (52/48)
    dry_run: bool = False                 # read, never write

    def __post_init__(self) -> None:
        if isinstance(self.bus, dict):
            self.bus = BusConfig(**self.bus)
        self.operating_modes = tuple(int(m) for m in self.operating_modes)
        self.max_step = tuple(float(s) for s in self.max_step)
        self.range_tolerance = tuple(float(s) for s in self.range_tolerance)
        n = len(JOINT_NAMES)
        if len(self.bus.ids) != n:
            raise ConfigError(f"{self.bus.name}.ids must list {n} servos ({', '.join(JOINT_NAMES)}), got {list(self.bus.ids)}")
        allowed = (int(OperatingMode.POSITION), int(OperatingMode.CURRENT_BASED_POSITION))
        if len(self.operating_modes) != n or any(m not in allowed for m in self.operating_modes):
            raise ConfigError(f"{self.bus.name}.operating_modes must be {n} values of 3 (position) or 5 "
                              f"(current-based position), got {list(self.operating_modes)}")
        if len(self.max_step) != n or any(not s > 0 for s in self.max_step):
            raise ConfigError(f"{self.bus.name}.max_step must be {n} positive values, got {list(self.max_step)}")
        if len(self.range_tolerance) != n or any(s < 0 for s in self.range_tolerance):
            raise ConfigError(f"{self.bus.name}.range_tolerance must be {n} values >= 0, got {list(self.range_tolerance)}")
        if not 0.0 < self.period_s <= 32.737:
            raise ConfigError(f"{self.bus.name}.period_s must be in (0, 32.737] s (Profile Velocity range), got {self.period_s}")
        if not 0 <= self.profile_acceleration_ms <= self.profile_ms // 2:
            raise ConfigError(f"{self.bus.name}.profile_acceleration_ms must be in 0..{self.profile_ms // 2} "
                              f"(half the profile time), got {self.profile_acceleration_ms}")
        if self.goal_current_ma <= 0:
            raise ConfigError(f"{self.bus.name}.goal_current_ma must be > 0, got {self.goal_current_ma}")

    @property
    def profile_ms(self) -> int:
        return int(round(self.period_s * 1000))


class DynamixelFollower(CalibratedArm, Robot):
    """A :class:`movgrasp.robot.base.Robot` on real servos.

    Known while disconnected (from the calibration file, no port opened):
    :attr:`joint_names`, :attr:`joint_low`, :attr:`joint_high`,
    :attr:`observation_features`, :attr:`action_features`. ``send`` (the base
    class's) refuses non-finite commands, clips with :meth:`clip` and returns the
    command actually sent. ``camera`` is any object with ``connect()``,
    ``read() -> uint8 [64, 128, 3] RGB`` and ``disconnect()``
    (:class:`movgrasp.robot.camera.Camera`); :meth:`observe` reads both.
    """

    name = "openmanipulator_x_dynamixel"

    def __init__(self, config: FollowerConfig, camera=None, bus: DynamixelBus | None = None) -> None:
        self.config = config
        self.camera = camera
        self.bus = bus if bus is not None else DynamixelBus(config.bus)
        self._calibration: Calibration | None = None
        self._connected = False
        self._torque_on = False
        self._last_sent: np.ndarray | None = None
        self.last_joints: np.ndarray | None = None
        self.sent_steps = 0
        self.clipped_steps = 0

    # ------------------------------------------------------------ properties
    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def dry_run(self) -> bool:
        return self.config.dry_run


    @property
    def joint_low(self) -> np.ndarray:
        return self.calibration.lower.astype(np.float32)

    @property
    def joint_high(self) -> np.ndarray:
        return self.calibration.upper.astype(np.float32)

    @property
    def observation_features(self) -> dict:
        features = dict(super().observation_features)
        if self.camera is not None:
            shape = (self.camera.config.height, self.camera.config.width, 3)
            features["image"] = {"shape": shape, "dtype": "uint8", "names": ("height", "width", "rgb")}
        return features

    @property
    def last_sent(self) -> np.ndarray | None:
        return None if self._last_sent is None else self._last_sent.astype(np.float32)

    # ------------------------------------------------------------ connect
    def connect(self) -> None:
        """Open the bus, check servos and calibration, configure, switch torque on."""
        if self._connected:
            return
        calibration = self.calibration  # a bad file is reported before the port is touched
        self.bus.connect()
        atexit.register(self.disconnect)
        try:
            self._check_servos(calibration)
            if not self.dry_run:
                self._configure(calibration)
            if self.camera is not None:
                self.camera.connect()
        except BaseException:
            self._safe_stop()
            raise
        self._connected = True

    def _check_servos(self, calibration: Calibration) -> None:
        where = f"{self.config.bus.name} bus {self.config.bus.port}"
        for dxl_id in self.bus.ids:
            status = self.bus.read("hardware_error_status", dxl_id)
            if status:
                raise HardwareError(
                    f"{where}: servo ID {dxl_id} reports a hardware error ({describe_hardware_error(status)}): "
                    "power-cycle the arm, and check the load and the supply voltage"
                )
        joints = calibration.to_units(self.bus.sync_read("present_position")).astype(np.float64)
        for k, j in enumerate(calibration.joints):
            tol = self.config.range_tolerance[k]
            if not j.min - tol <= joints[k] <= j.max + tol:
                raise HardwareError(
                    f"{where}: joint {j.name} (ID {j.id}) is at {joints[k]:+.3f} {j.unit}, outside its calibrated "
                    f"range [{j.min:+.3f}, {j.max:+.3f}] by more than {tol:g} {j.unit}: {calibration.source} does not match "
                    "this arm (rerun calibrate) or the joint was moved past its limit"
                )
        self.last_joints = joints.astype(np.float32)
        self._last_sent = np.clip(joints, calibration.lower, calibration.upper)

    def _configure(self, calibration: Calibration) -> None:
        bus, cfg = self.bus, self.config
        bus.write_all("torque_enable", [int(TorqueEnable.OFF)] * len(bus.ids))  # EEPROM is writable only with torque off
        for k, dxl_id in enumerate(bus.ids):
            j = calibration.joints[k]
            if bus.read("operating_mode", dxl_id) != cfg.operating_modes[k]:
                bus.write("operating_mode", dxl_id, cfg.operating_modes[k])
            drive = bus.read("drive_mode", dxl_id)
            if not drive & DriveMode.TIME_BASED_PROFILE:
                bus.write("drive_mode", dxl_id, drive | DriveMode.TIME_BASED_PROFILE)
            if cfg.write_servo_limits:
                lo, hi = sorted((j.to_ticks(j.min), j.to_ticks(j.max)))
                if bus.read("min_position_limit", dxl_id) != lo:
                    bus.write("min_position_limit", dxl_id, lo)
                if bus.read("max_position_limit", dxl_id) != hi:
                    bus.write("max_position_limit", dxl_id, hi)
            if cfg.operating_modes[k] == OperatingMode.CURRENT_BASED_POSITION:
                bus.write("goal_current", dxl_id, int(round(cfg.goal_current_ma / CURRENT_UNIT_MA)))
        n = len(bus.ids)
        bus.write_all("profile_acceleration", [cfg.profile_acceleration_ms] * n)
        bus.write_all("profile_velocity", [cfg.profile_ms] * n)
        # The goal is the clipped present position, so enabling torque does not jump.
        bus.write_all("goal_position", calibration.to_ticks(self._last_sent))
        bus.write_all("torque_enable", [int(TorqueEnable.ON)] * n)
        self._torque_on = True

    # ------------------------------------------------------------ per step
    def read_joints(self) -> np.ndarray:
        """Measured joints, float32 [5] (one Sync Read)."""
        try:
            ticks = self.bus.sync_read("present_position")
        except BaseException:
            self._safe_stop()
            raise
        self.last_joints = self.calibration.to_units(ticks)
        return self.last_joints

    def observe(self) -> dict[str, np.ndarray]:
        """``{"image": uint8 [64, 128, 3] RGB, "joints": float32 [5]}``."""
        if not self._connected:
            raise HardwareError(f"{self.config.bus.name}: observe() before connect()")
        if self.camera is None:
            raise HardwareError(f"{self.config.bus.name}: no camera configured (robot.camera in conf/robot/hardware.yaml)")
        try:
            image = self.camera.read()
        except BaseException:
            self._safe_stop()
            raise
        return {"image": image, "joints": self.read_joints()}

    def clip(self, command: Sequence[float]) -> np.ndarray:
        """The command ``send`` would send now: the calibrated limits, then at most
        ``max_step`` away from the previous goal. float32 [5]."""
        target = super().clip(command).astype(np.float64)
        if self._last_sent is not None:
            step = np.asarray(self.config.max_step)
            target = np.clip(target, self._last_sent - step, self._last_sent + step)
        if not np.allclose(target, np.asarray(command, dtype=np.float64), atol=1e-6):
            self.clipped_steps += 1
        return target.astype(np.float32)

    def _write(self, command: np.ndarray) -> None:
        self._write_goal(np.asarray(command, dtype=np.float64))
        self.sent_steps += 1

    def hold(self) -> np.ndarray:
        """Stop where the arm is: goal := present position (within limits). Returns it."""
        joints = self.read_joints().astype(np.float64)
        target = np.clip(joints, self.calibration.lower, self.calibration.upper)
        self._write_goal(target)
        return target.astype(np.float32)

    def _write_goal(self, target: np.ndarray) -> None:
        if not self.dry_run:
            try:
                self.bus.sync_write("goal_position", self.calibration.to_ticks(target))
            except BaseException:
                self._safe_stop()
                raise
        self._last_sent = target

    # ------------------------------------------------------------ shutdown
    def _safe_stop(self) -> None:
        with deferred_signals():
            if not self.dry_run:
                self.bus.torque_off()
            self._torque_on = False
            if self.camera is not None:
                try:
                    self.camera.disconnect()
                except Exception:
                    pass
            self.bus.close()
            self._connected = False
            atexit.unregister(self.disconnect)

    def disconnect(self) -> None:
        """Switch torque off (unless dry-run), close the bus and the camera. Idempotent."""
        if not self._connected and not self.bus.is_connected:
            return
        self._safe_stop()
