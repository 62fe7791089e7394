"""Ticks <-> joint units for one arm, with per-joint offsets, directions and limits.

The joint space is the twin's (``open_manipulator_x.xml``, ``movgrasp.robot.base``): joint1..joint4
in rad, the gripper as finger travel in m (0 = pads 40 mm apart; closed -0.010, open 0.0175). For each servo

    value = direction * (ticks - zero_ticks) * units_per_tick
    ticks = zero_ticks + direction * value / units_per_tick      (rounded)

``units_per_tick`` is 2 pi / 4096 for the arm joints (e-Manual 2.4.22: 0.088 deg per
tick) and, for the gripper, measured by the ``calibrate`` command from the ticks at the
closed and open ends of the stroke. ``min``/``max`` are the calibrated limits every
command is clipped to (in joint units).

The file is JSON (``calibration/<arm>.json``), written atomically by
``python -m movgrasp.robot.dynamixel.calibrate``; see :func:`calibrate_arm`.
"""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from movgrasp.errors import ConfigError, DataFormatError, HardwareError
from movgrasp.io import write_json
from movgrasp.robot.base import JOINT_NAMES
from movgrasp.robot.dynamixel.tables import POSITION_MODE_RANGE, TICKS_PER_REVOLUTION, XM430_W350_MODEL_NUMBER

FORMAT = "movgrasp-dynamixel-calibration"
VERSION = 1
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_REVOLUTION


@dataclass
class JointCalibration:
    """Calibration of one servo."""

    name: str
    id: int
    zero_ticks: float       # ticks at joint value 0
    direction: int          # +1: ticks grow with the joint value; -1: they shrink
    units_per_tick: float   # rad (or m for the gripper) per tick, > 0
    min: float              # lower limit, joint units
    max: float              # upper limit, joint units
    unit: str = "rad"

    def to_units(self, ticks: float) -> float:
        return self.direction * (ticks - self.zero_ticks) * self.units_per_tick

    def to_ticks(self, value: float) -> int:
        return int(round(self.zero_ticks + self.direction * value / self.units_per_tick))


@dataclass
class Calibration:
    """Calibration of one arm (five servos, in joint order j1..j4, gripper)."""

    joints: list[JointCalibration]
    arm: str = "follower"
    model_number: int = XM430_W350_MODEL_NUMBER
    source: str = field(default="", compare=False)  # file it was read from, for messages

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(j.id for j in self.joints)

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.min for j in self.joints], dtype=np.float64)

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.max for j in self.joints], dtype=np.float64)

    def to_units(self, ticks: Sequence[float]) -> np.ndarray:
        """float32 [n] joint values from servo ticks."""
        return np.array([j.to_units(t) for j, t in zip(self.joints, ticks, strict=True)], dtype=np.float32)

    def to_ticks(self, values: Sequence[float]) -> np.ndarray:
        """int64 [n] servo ticks from joint values."""
        return np.array([j.to_ticks(float(v)) for j, v in zip(self.joints, values, strict=True)], dtype=np.int64)

    def validate(self, expected_ids: Sequence[int] | None = None) -> "Calibration":
        """Check every joint maps its limits into the servo's position range 0..4095."""
        where = f"calibration {self.source or self.arm}"
        if expected_ids is not None and tuple(expected_ids) != self.ids:
            raise HardwareError(
                f"{where} is for servo IDs {list(self.ids)} but {self.arm}.ids is {list(expected_ids)}: "
                f"use the file made for this arm or rerun calibrate"
            )
        lo, hi = POSITION_MODE_RANGE
        for j in self.joints:
            if j.direction not in (1, -1):
                raise HardwareError(f"{where}: joint {j.name} direction {j.direction} must be 1 or -1")
            if not (math.isfinite(j.units_per_tick) and j.units_per_tick > 0):
                raise HardwareError(f"{where}: joint {j.name} units_per_tick {j.units_per_tick} must be > 0")
            if not (math.isfinite(j.min) and math.isfinite(j.max) and j.min < j.max):
                raise HardwareError(f"{where}: joint {j.name} limits [{j.min}, {j.max}] must satisfy min < max")
            for label, value in (("min", j.min), ("max", j.max)):
                ticks = j.to_ticks(value)
                if not lo <= ticks <= hi:
                    raise HardwareError(
                        f"{where}: joint {j.name} (ID {j.id}) limit {label}={value:.4g} {j.unit} maps to tick "
                        f"{ticks}, outside the servo's position range {lo}..{hi}: rerun calibrate"
                    )
        return self

    def to_json(self) -> dict:
        return {
            "format": FORMAT,
            "version": VERSION,
            "arm": self.arm,
            "model_number": self.model_number,
            "joints": [asdict(j) for j in self.joints],
        }


def save_calibration(path: str | Path, calibration: Calibration) -> Path:
    calibration.validate()
    write_json(path, calibration.to_json())
    return Path(path)


def load_calibration(path: str | Path, expected_ids: Sequence[int] | None = None) -> Calibration:
    """Read and validate a calibration file; errors name the file and the key."""
    path = Path(path)
    if not path.is_file():
        raise HardwareError(
            f"calibration file {path} not found: run `python -m movgrasp.robot.dynamixel.calibrate` for this arm "
            "or set the arm's calibration path in conf/robot/hardware.yaml"
        )
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataFormatError(f"{path}: not a JSON calibration file ({exc})") from None
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise DataFormatError(f"{path}: key 'format' must be {FORMAT!r}")
    if raw.get("version") != VERSION:
        raise DataFormatError(f"{path}: key 'version' is {raw.get('version')!r}, this software reads {VERSION}")
    joints_raw = raw.get("joints")
    if not isinstance(joints_raw, list) or len(joints_raw) != len(JOINT_NAMES):
        raise DataFormatError(f"{path}: key 'joints' must list {len(JOINT_NAMES)} joints ({', '.join(JOINT_NAMES)})")
    joints = []
    for k, item in enumerate(joints_raw):
        try:
            joints.append(
                JointCalibration(
                    name=str(item["name"]),
                    id=int(item["id"]),
                    zero_ticks=float(item["zero_ticks"]),
                    direction=int(item["direction"]),
                    units_per_tick=float(item["units_per_tick"]),
                    min=float(item["min"]),
                    max=float(item["max"]),
                    unit=str(item.get("unit", "rad")),
                )
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise DataFormatError(f"{path}: key 'joints[{k}]' is incomplete or malformed ({exc!r})") from None
    calibration = Calibration(
        joints=joints,
        arm=str(raw.get("arm", "")),
        model_number=int(raw.get("model_number", XM430_W350_MODEL_NUMBER)),
        source=str(path),
    )
    return calibration.validate(expected_ids)


# --------------------------------------------------------------------------- procedure
@dataclass
class CalibrateConfig:
    """The ``calibrate`` procedure (conf/robot/hardware.yaml: ``calibrate``)."""

    # Sign of each arm joint: +1 when the servo's ticks grow with the twin's joint angle.
    # The OpenManipulator-X is assembled so that all four are +1 (ROBOTIS URDF).
    directions: tuple[int, ...] = (1, 1, 1, 1)
    gripper_closed_m: float = -0.010   # finger travel at the closed end (twin's joint range)
    gripper_open_m: float = 0.0175     # finger travel at the open end (twin's joint range)
    limit_margin_rad: float = 0.05     # the sweep's extremes are shrunk by this much
    min_sweep_rad: float = 0.2         # a joint swept less than this is reported
    sample_period_s: float = 0.02      # how often the sweep samples present position

    def __post_init__(self) -> None:
        self.directions = tuple(int(d) for d in self.directions)
        if len(self.directions) != 4 or any(d not in (1, -1) for d in self.directions):
            raise ConfigError(f"calibrate.directions must be four values of 1 or -1, got {list(self.directions)}")
        if not self.gripper_open_m > self.gripper_closed_m:
            raise ConfigError("calibrate.gripper_open_m must be greater than calibrate.gripper_closed_m")
        if self.limit_margin_rad < 0 or self.sample_period_s <= 0:
            raise ConfigError("calibrate.limit_margin_rad must be >= 0 and calibrate.sample_period_s > 0")


def calibrate_arm(
    bus,
    config: CalibrateConfig,
    arm: str = "follower",
    input_fn: Callable[[str], str] = input,
    print_fn: Callable[[str], None] = print,
) -> Calibration:
    """Interactive calibration with torque off (the operator moves the arm by hand).

    1. Zero pose: j1..j4 at 0 rad (the arm upright, as in the twin with all joints
       zero) and the gripper fully closed -> ``zero_ticks`` of j1..j4 and the gripper's
       closed ticks.
    2. Gripper fully open -> the gripper's direction and ``units_per_tick`` from the
       stroke ``gripper_closed_m``..``gripper_open_m``.
    3. Sweep: every arm joint slowly through its full safe range while present
       positions are sampled -> limits, shrunk by ``limit_margin_rad``.

    ``bus`` is a connected :class:`~movgrasp.robot.dynamixel.bus.DynamixelBus`.
    """
    bus.torque_off()
    ids = bus.ids
    if len(ids) != len(JOINT_NAMES):
        raise ConfigError(f"{arm}.ids must list {len(JOINT_NAMES)} servos ({', '.join(JOINT_NAMES)}), got {list(ids)}")

    input_fn(f"[{arm}] Move the arm to the zero pose (j1..j4 at 0 rad, upright) with the gripper closed; press Enter ")
    zero = bus.sync_read("present_position")
    input_fn(f"[{arm}] Open the gripper fully; press Enter ")
    opened = bus.sync_read("present_position")
    stroke_ticks = float(opened[4] - zero[4])
    if abs(stroke_ticks) < 10:
        raise HardwareError(
            f"{arm}: the gripper (ID {ids[4]}) moved only {abs(stroke_ticks):.0f} ticks between closed and open: "
            "open it fully at the second prompt"
        )

    samples: list[np.ndarray] = [zero, opened]
    stop = threading.Event()
    failure: list[BaseException] = []

    def sample() -> None:
        while not stop.is_set():
            try:
                samples.append(bus.sync_read("present_position"))
            except BaseException as exc:  # reported in the main thread
                failure.append(exc)
                return
            time.sleep(config.sample_period_s)

    sampler = threading.Thread(target=sample, name=f"{arm}-calibration-sweep", daemon=True)
    sampler.start()
    try:
        input_fn(f"[{arm}] Move every arm joint slowly through its full safe range, then press Enter ")
    finally:
        stop.set()
        sampler.join()
    if failure:
        raise failure[0]
    ticks = np.stack(samples)

    joints = []
    for k in range(4):
        j = JointCalibration(
            name=JOINT_NAMES[k], id=ids[k], zero_ticks=float(zero[k]), direction=config.directions[k],
            units_per_tick=RAD_PER_TICK, min=0.0, max=0.0,
        )
        values = np.array([j.to_units(t) for t in ticks[:, k]])
        swept = float(values.max() - values.min())
        if swept < config.min_sweep_rad:
            raise HardwareError(
                f"{arm}: joint {j.name} (ID {j.id}) moved only {swept:.3f} rad during the sweep (at least "
                f"{config.min_sweep_rad} rad expected): move every joint through its range at the third prompt"
            )
        j.min = float(values.min()) + config.limit_margin_rad
        j.max = float(values.max()) - config.limit_margin_rad
        joints.append(j)

    travel = config.gripper_open_m - config.gripper_closed_m
    direction = 1 if stroke_ticks > 0 else -1
    units_per_tick = travel / abs(stroke_ticks)
    gripper = JointCalibration(
        name="gripper", id=ids[4], zero_ticks=float(zero[4]) - direction * config.gripper_closed_m / units_per_tick,
        direction=direction, units_per_tick=units_per_tick, min=config.gripper_closed_m,
        max=config.gripper_open_m, unit="m",
    )
    joints.append(gripper)
    calibration = Calibration(joints=joints, arm=arm, model_number=bus.config.model_number).validate()
    for j in joints:
        print_fn(f"  {j.name:8s} ID {j.id:3d}  zero {j.zero_ticks:7.1f} ticks  dir {j.direction:+d}  "
                 f"limits [{j.min:+.3f}, {j.max:+.3f}] {j.unit}")
    return calibration


class CalibratedArm:
    """Mixin: an arm whose ``config`` names a calibration file and a bus; loaded once, on first use."""

    _calibration: "Calibration | None" = None

    @property
    def calibration(self) -> "Calibration":
        if self._calibration is None:
            self._calibration = load_calibration(self.config.calibration, expected_ids=self.config.bus.ids)
        return self._calibration
