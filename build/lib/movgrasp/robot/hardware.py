"""The hardware backend in one place: its config and the env factory built from it.

:class:`HardwareConfig` is all of conf/robot/hardware.yaml, as dataclasses;
:func:`hardware_config_from_dict` builds it from the ``robot`` mapping. Each section is
its own module's config (``follower``, ``leader``, ``camera``, ``env``, ``calibrate``),
imported only when the builder runs, but ``record``: :class:`RecordConfig`, the timing and
set-up of leader-follower teaching on the arm, is defined here (the recorder that runs it is
:mod:`movgrasp.teleop.leader_follower`). :class:`HardwareEnvFactory` is ``evaluate``'s
``env_factory`` on the real arm. Importing this module needs neither ``dynamixel_sdk`` nor a
serial port.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from movgrasp.configs import config_from_mapping
from movgrasp.data.episode import META_OBJECTS
from movgrasp.errors import ConfigError
from movgrasp.robot.hardware_env import HardwareEnvConfig, HardwareGraspEnv, KeyboardOperator, TrialOperator
from movgrasp.vocabulary import LANES, TAUGHT_LANES


@dataclass
class RecordConfig:
    """conf/robot/hardware.yaml: ``record``."""

    out_dir: str = "data/raw/hardware"      # where episodes are written (add it with `dvc add`)
    episode_steps: int = 140                # 14 s at 10 Hz, the sim logs' length (augment needs equal lengths)
    period_s: float = 0.1                   # control period (10 Hz)
    watchdog_s: float = 0.1                 # a command later than this after its observation is not sent
    lanes: tuple[str, ...] = TAUGHT_LANES  # one episode per entry, in order (taught lanes, paper)
    condition: str = "fixed-50"             # belt condition the operator runs (paper: slowest, 50 rpm)
    conditions: tuple[str, ...] = ()        # one condition per entry of lanes; empty = condition for all
    object: str = "red_cylinder"
    operator: str = "leader-follower"
    sync_tolerance: float = 0.05            # follower within this of the leader before recording starts
    sync_timeout_s: float = 10.0
    file_pattern: str = "hardware_{index:03d}_lane{lane}.npz"   # fields: index, lane, condition
    start_index: int = 0

    def __post_init__(self) -> None:
        self.lanes = tuple(str(v) for v in self.lanes)
        self.conditions = tuple(str(v) for v in self.conditions)
        if self.episode_steps < 2 or not self.period_s > 0 or not self.watchdog_s > 0:
            raise ConfigError("record.episode_steps must be >= 2, record.period_s and record.watchdog_s > 0")
        if not self.lanes:
            raise ConfigError("record.lanes is empty: list one lane per episode, e.g. [A, C, E]")
        # Checked here too, before any recording: write_episode refuses them in meta afterwards.
        if any(lane not in LANES for lane in self.lanes):
            raise ConfigError(f"record.lanes must each be one of {list(LANES)}, got {list(self.lanes)}")
        if self.object not in META_OBJECTS:
            raise ConfigError(f"record.object must be one of {list(META_OBJECTS)}, got {self.object!r}")
        if self.conditions and len(self.conditions) != len(self.lanes):
            raise ConfigError(f"record.conditions must be empty or list one condition per lane ({len(self.lanes)}), "
                              f"got {list(self.conditions)}")

    def condition_of(self, k: int) -> str:
        """The belt condition of episode ``k`` (0-based, in ``lanes`` order)."""
        return self.conditions[k] if self.conditions else self.condition


@dataclass
class HardwareConfig:
    """All of conf/robot/hardware.yaml, as dataclasses."""

    follower: Any = None   # FollowerConfig
    leader: Any = None     # LeaderConfig
    camera: Any = None     # CameraConfig
    env: HardwareEnvConfig = field(default_factory=HardwareEnvConfig)
    calibrate: Any = None  # CalibrateConfig
    record: Any = None     # RecordConfig
    backend: str = "hardware"


def _section(cls, raw: dict | None, key: str, **extra):
    return config_from_mapping(cls, {**(raw or {}), **extra}, f"robot.{key}")


def hardware_config_from_dict(raw: dict) -> HardwareConfig:
    """Build :class:`HardwareConfig` from the ``robot`` mapping (plain dict, e.g. from OmegaConf)."""
    from movgrasp.robot.camera import CameraConfig
    from movgrasp.robot.dynamixel.bus import BusConfig
    from movgrasp.robot.dynamixel.calibration import CalibrateConfig
    from movgrasp.robot.dynamixel.follower import FollowerConfig
    from movgrasp.robot.dynamixel.leader import LeaderConfig

    if raw.get("backend", "hardware") != "hardware":
        raise ConfigError(f"robot.backend is {raw.get('backend')!r}; this builder reads the 'hardware' backend")
    period = float(raw.get("period_s", 0.1))
    dry_run = bool(raw.get("dry_run", False))

    def bus(key: str) -> BusConfig:
        section = dict(raw.get(key) or {})
        fields = {k: section.pop(k) for k in ("port", "baudrate", "ids", "model_number", "retries") if k in section}
        return _section(BusConfig, fields, f"{key}", name=f"robot.{key}"), section

    fbus, fsec = bus("follower")
    lbus, lsec = bus("leader")
    return HardwareConfig(
        follower=_section(FollowerConfig, fsec, "follower", bus=fbus, period_s=period, dry_run=dry_run),
        leader=_section(LeaderConfig, lsec, "leader", bus=lbus, dry_run=dry_run),
        camera=_section(CameraConfig, raw.get("camera"), "camera"),
        env=_section(HardwareEnvConfig, raw.get("env"), "env", period_s=period),
        calibrate=_section(CalibrateConfig, raw.get("calibrate"), "calibrate"),
        record=_section(RecordConfig, raw.get("record"), "record", period_s=period),
    )


class HardwareEnvFactory:
    """The ``env_factory`` of ``evaluate`` with ``robot.backend=hardware``.

    Every env it makes (one per episode length, ``factory(episode_steps)``) drives the
    same follower and camera, built once from ``config``: one serial port, one device.
    Each runs ``episode_steps`` steps per trial (the trial grid's length, in place of
    ``env.max_steps``) and asks ``operator`` (default: the terminal) to set up and judge
    each trial. It is not picklable: evaluation on hardware runs in this process.
    """

    def __init__(self, config: HardwareConfig, operator: TrialOperator | None = None, robot=None) -> None:
        from movgrasp.robot.camera import Camera
        from movgrasp.robot.dynamixel.follower import DynamixelFollower

        self.config = config
        self.operator = operator if operator is not None else KeyboardOperator()
        self.robot = robot if robot is not None else DynamixelFollower(config.follower, camera=Camera(config.camera))

    def __call__(self, episode_steps: int) -> HardwareGraspEnv:
        import dataclasses

        env_cfg = dataclasses.replace(self.config.env, max_steps=int(episode_steps))
        return HardwareGraspEnv(self.robot, env_cfg, self.operator)
