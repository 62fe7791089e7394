"""Configuration of the conveyor-grasp twin (mirrored in ``conf/world/default.yaml``).

Geometry follows the paper's setup (Sec. IV-A, IV-B; Fig. 3): a conveyor carrying the
object left to right past an OpenManipulator-X, five lanes A-E across the belt (taught
A, C, E; untaught B, D), 64x128 RGB frames at 10 Hz, 14 s (140 steps) per episode.
World frame: joint-1 axis = z axis, the arm faces +y, belt surface z = 0, belt moves +x.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from movgrasp.configs import config_from_mapping
from movgrasp.errors import ConfigError
from movgrasp.vocabulary import IMAGE_SHAPE, LANES



def _default_lanes() -> dict[str, float]:
    # Across-belt position (world y, m) of each lane's centre line. A is nearest the robot.
    # The arm reaches ~0.245 m with the gripper pointing down at belt height, so the far
    # lane keeps 25 mm of margin; the lanes are 25 mm apart (5 lanes over 0.1 m).
    return {"A": 0.12, "B": 0.145, "C": 0.17, "D": 0.195, "E": 0.22}


@dataclass
class WorldConfig:
    """Every number of the twin a user may want to change.

    Attributes mirror ``conf/world/default.yaml`` one to one; :meth:`validate` names the
    offending key and the allowed values.
    """

    roller_radius_m: float = 0.020  # drive-roller radius: belt speed = rpm * 2 pi / 60 * r
    control_dt_s: float = 0.1  # one env step = one 10 Hz control period (paper: 10 Hz)
    physics_dt_s: float = 0.002  # MuJoCo timestep (grasp stability needs <= 2 ms)
    substeps_per_update: int = 5  # physics steps between belt/event updates (10 ms)
    episode_steps: int = 140  # 14 s, the paper's episode length
    image_height: int = IMAGE_SHAPE[0]  # must equal the scene camera's frame (IMAGE_SHAPE)
    image_width: int = IMAGE_SHAPE[1]
    camera: str = "overhead"  # training camera name in scene.xml
    lanes: dict[str, float] = field(default_factory=_default_lanes)
    object_start_x_m: float = -0.30  # where the object is put on the belt (upstream, image left edge)
    reach_x_m: float = 0.0  # "reaches the robot": the object crosses the plane x = 0 of joint 1
    start_jitter_m: float = 0.004  # per-trial uniform jitter of the start position, each axis (hand placement)
    release_jitter_s: float = 0.1  # per-trial uniform jitter of the release time in [0, this]
    default_object: str = "red_cylinder"
    default_lane: str = "C"
    default_condition: str = "fixed-50"
    success_height_m: float = 0.03  # success: held >= 3 cm above the belt ...
    success_window_s: float = 1.0  # ... for the last 1 s of the episode
    tipped_angle_deg: float = 45.0  # an upright object tilted more than this counts as tipped
    step_before_arrival_s: tuple[float, float] = (0.5, 1.5)  # seeded range: step change this long before arrival
    random_segment_s: tuple[float, float] = (1.0, 3.0)  # seeded random profile: segment durations
    rpm_range: tuple[float, float] = (50.0, 100.0)  # the paper's conveyor speed range (50-100 rpm); random profiles draw from it
    # The speeds the twin's belt may be asked for in evaluation: its extrapolation range, beyond the paper's
    # conveyor (the generalisation task runs 30-150 rpm). Must contain rpm_range.
    rpm_limits: tuple[float, float] = (20.0, 160.0)
    push_speed_m_s: float = 0.12  # lane-change push: speed cap of the reaching tool
    push_force_n: float = 2.0  # lane-change push: force limit, applied at the object's base
    carry_speed_m_s: float = 0.4  # take-off event: speed of the hand carrying the object
    carry_height_m: float = 0.10  # take-off event: lift above the belt
    roll_speed_m_s: float = 0.6  # rolling-ball event: across-belt launch speed (rolling resistance slows it ~0.7 m/s^2)

    @property
    def control_substeps(self) -> int:
        return int(round(self.control_dt_s / self.physics_dt_s))

    def belt_speed(self, rpm: float) -> float:
        """Belt surface speed (m/s) for a roller speed in rpm."""
        return rpm * 2.0 * math.pi / 60.0 * self.roller_radius_m

    def validate(self) -> "WorldConfig":
        positive = (
            "roller_radius_m",
            "control_dt_s",
            "physics_dt_s",
            "success_height_m",
            "success_window_s",
            "push_speed_m_s",
            "push_force_n",
            "carry_speed_m_s",
            "carry_height_m",
            "roll_speed_m_s",
        )
        for key in positive:
            value = getattr(self, key)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ConfigError(f"world.{key} must be a positive number, got {value!r}")
        for key in ("episode_steps", "substeps_per_update"):
            value = getattr(self, key)
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise ConfigError(f"world.{key} must be a positive integer, got {value!r}")
        if (self.image_height, self.image_width) != IMAGE_SHAPE[:2]:
            raise ConfigError(
                f"world.image_height/image_width must be {IMAGE_SHAPE[0]}x{IMAGE_SHAPE[1]} "
                f"(the scene camera's frame), got {self.image_height}x{self.image_width}"
            )
        ratio = self.control_dt_s / self.physics_dt_s
        if abs(ratio - round(ratio)) > 1e-6:
            raise ConfigError(
                f"world.control_dt_s ({self.control_dt_s}) must be a whole multiple of "
                f"world.physics_dt_s ({self.physics_dt_s})"
            )
        if self.control_substeps % self.substeps_per_update:
            raise ConfigError(
                f"world.substeps_per_update ({self.substeps_per_update}) must divide the "
                f"{self.control_substeps} physics steps of one control step"
            )
        if set(self.lanes) != set(LANES):
            raise ConfigError(f"world.lanes must name exactly the lanes {list(LANES)}, got {sorted(self.lanes)}")
        for name, y in self.lanes.items():
            if not isinstance(y, (int, float)) or not 0.09 <= y <= 0.245:
                raise ConfigError(f"world.lanes.{name} must lie on the belt within reach (0.09-0.245 m), got {y!r}")
        if self.default_lane not in LANES:
            raise ConfigError(f"world.default_lane must be one of {list(LANES)}, got {self.default_lane!r}")
        for key in ("start_jitter_m", "release_jitter_s"):
            value = getattr(self, key)
            if not isinstance(value, (int, float)) or value < 0:
                raise ConfigError(f"world.{key} must be >= 0, got {value!r}")
        for key in ("step_before_arrival_s", "random_segment_s", "rpm_range", "rpm_limits"):
            lo, hi = _pair(getattr(self, key), f"world.{key}")
            if lo <= 0 or hi < lo:
                raise ConfigError(f"world.{key} must be [low, high] with 0 < low <= high, got {[lo, hi]}")
        (lo, hi), (low, high) = _pair(self.rpm_range, "world.rpm_range"), _pair(self.rpm_limits, "world.rpm_limits")
        if not low <= lo <= hi <= high:
            raise ConfigError(f"world.rpm_limits [{low:g}, {high:g}] must contain world.rpm_range [{lo:g}, {hi:g}]")
        if not 0 < self.tipped_angle_deg < 90:
            raise ConfigError(f"world.tipped_angle_deg must be in (0, 90), got {self.tipped_angle_deg!r}")
        if self.object_start_x_m >= self.reach_x_m:
            raise ConfigError("world.object_start_x_m must be upstream of (less than) world.reach_x_m")
        return self

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        for key in ("step_before_arrival_s", "random_segment_s", "rpm_range", "rpm_limits"):
            out[key] = list(out[key])
        # rpm_limits only when changed: teaching logs embed this dict (meta "world"), so the paper's
        # logs keep their bytes from before the key existed (and DVC re-runs nothing downstream of teach).
        if tuple(self.rpm_limits) == WorldConfig.__dataclass_fields__["rpm_limits"].default:
            del out["rpm_limits"]
        return out

    @classmethod
    def from_dict(cls, values: dict[str, Any] | None) -> "WorldConfig":
        """Build from a plain mapping (e.g. the composed Hydra ``world`` group); unknown keys are errors."""
        return config_from_mapping(cls, values or {}, "world").validate()


def _pair(value: Any, key: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{key} must be a pair [low, high] of numbers, got {value!r}") from None
    return lo, hi
