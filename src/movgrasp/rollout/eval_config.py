"""The ``eval`` config of an evaluation (media, events, the trial grid's settings) and its validated reader."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np

from movgrasp.errors import ConfigError
from movgrasp.rollout.grid import GridConfig, parse_grid
from movgrasp.rollout.labels import LabelConfig
from movgrasp.rollout.loop import LoopConfig
from movgrasp.rollout.vector import VectorConfig
from movgrasp.vocabulary import TAUGHT_LANES, run_name


VIDEO_FORMATS = ("gif", "mp4")
#: ``eval.record``: recordings written beside the videos, of the same trials (``none``: videos only).
RECORD_FORMATS = ("none", "rerun")
#: What a recording keeps of a trial besides its frames: the loop's arrays and these ``info`` entries.
TRACE_INFO_KEYS = ("time", "belt_rpm", "object_pos", "gripper_opening")


@dataclass(frozen=True)
class MediaConfig:
    """Rollout videos and filmstrip frames (``eval.record_images``, ``eval.video_format``, ``eval.video_fps``,
    ``eval.record``)."""

    #: Record camera frames, and write one success and one failure video (and npz) per task.
    record_images: bool = True
    video_format: str = "gif"
    video_fps: int = 10
    #: Videos are enlarged by this whole factor (nearest neighbour) so 64x128 frames are viewable.
    video_scale: int = 3
    #: ``rerun``: also write the videos' trials as ``recordings/<task>-<success|failure>.rrd``.
    record: str = "none"


@dataclass(frozen=True)
class EventConfig:
    """Timing of the disturbance events (``eval.event_lead_s``)."""

    #: Seeded range [s]: a disturbance happens this long before the object would reach the robot.
    lead_s: tuple[float, float] = (0.5, 1.0)


@dataclass(frozen=True)
class EvalConfig:
    """The ``eval`` config group, parsed (``conf/eval/default.yaml``)."""

    grid: GridConfig
    loop: LoopConfig = LoopConfig()
    vector: VectorConfig = VectorConfig()
    labels: LabelConfig = LabelConfig()
    media: MediaConfig = MediaConfig()
    events: EventConfig = EventConfig()

    def to_dict(self) -> dict[str, Any]:
        return {
            "grid": {
                "tasks": {k: asdict(v) for k, v in sorted(self.grid.tasks.items())},
                "run_tasks": list(self.grid.run_tasks),
                "seed_base": self.grid.seed_base,
                "objects": list(self.grid.objects),
                "taught_lanes": list(self.grid.taught_lanes),
            },
            "loop": asdict(self.loop),
            "labels": asdict(self.labels),
            # `record` only when set: runs without recordings keep their fingerprints (and so
            # their resumable .partial/ batches) from before the option existed.
            "media": {k: v for k, v in asdict(self.media).items() if k != "record" or v != "none"},
            "events": asdict(self.events),
            "torch_threads": self.vector.torch_threads,
        }


@dataclass(frozen=True)
class RunInfo:
    """Which policy the rows belong to (the ``method``, ``model``, ``seed`` columns)."""

    method: str
    model: str
    seed: int
    backend: str = "sim"

    @property
    def name(self) -> str:
        return run_name(self.method, self.model, self.seed)


_EVAL_KEYS = {
    "seed_base", "run_tasks", "objects", "taught_lanes", "workers", "batch_size", "max_step_change",
    "record_images", "video_format", "video_fps", "labels", "tasks", "torch_threads", "event_lead_s", "record",
}


def _number(value: Any, key: str, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or (positive and value <= 0):
        raise ConfigError(f"{key}: expected a positive number, got {value!r}")
    return float(value)


def eval_config_from_mapping(raw: Mapping[str, Any], key: str = "eval", world: Any = None) -> EvalConfig:
    """Parse the composed ``eval`` mapping; unknown keys and bad values name their key.

    ``world`` (a :class:`movgrasp.world.WorldConfig`; default: its defaults) is the world the trials
    will run in: its ``lanes`` and ``rpm_limits`` bound the positions and speeds a task may list.
    """
    if world is None:
        from movgrasp.world.config import WorldConfig

        world = WorldConfig()
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{key}: expected a mapping, got {raw!r}")
    unknown = sorted(set(raw) - _EVAL_KEYS)
    if unknown:
        raise ConfigError(f"{key}.{unknown[0]}: unknown key (allowed: {', '.join(sorted(_EVAL_KEYS))})")
    grid = parse_grid(
        raw.get("tasks", {}),
        raw.get("run_tasks", ["table1"]),
        raw.get("objects", ["red_cylinder"]),
        raw.get("seed_base", 100000),
        raw.get("taught_lanes", list(TAUGHT_LANES)),
        lanes_y=world.lanes,
        rpm_limits=world.rpm_limits,
    )
    change = raw.get("max_step_change", list(LoopConfig.max_step_change))
    if isinstance(change, (str, bytes)) or not hasattr(change, "__iter__"):
        raise ConfigError(f"{key}.max_step_change: expected a list of numbers, got {change!r}")
    change = tuple(_number(v, f"{key}.max_step_change[{i}]") for i, v in enumerate(change))
    record = raw.get("record_images", True)
    if not isinstance(record, bool):
        raise ConfigError(f"{key}.record_images: expected true or false, got {record!r}")
    loop = LoopConfig(max_step_change=change, record_images=record)
    vector = VectorConfig(
        workers=raw.get("workers", 2), batch_size=raw.get("batch_size", 20), torch_threads=raw.get("torch_threads", 1)
    ).validate()
    labels_raw = raw.get("labels", {}) or {}
    if not isinstance(labels_raw, Mapping):
        raise ConfigError(f"{key}.labels: expected a mapping, got {labels_raw!r}")
    label_fields = set(LabelConfig.__dataclass_fields__)
    bad = sorted(set(labels_raw) - label_fields)
    if bad:
        raise ConfigError(f"{key}.labels.{bad[0]}: unknown key (allowed: {', '.join(sorted(label_fields))})")
    label_values: dict[str, Any] = {}
    for name, value in labels_raw.items():
        if isinstance(LabelConfig.__dataclass_fields__[name].default, int):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{key}.labels.{name}: expected an integer >= 1, got {value!r}")
            label_values[name] = int(value)
        else:
            label_values[name] = _number(value, f"{key}.labels.{name}")
    labels = LabelConfig(**label_values)
    video_format = raw.get("video_format", "gif")
    if video_format not in VIDEO_FORMATS:
        raise ConfigError(f"{key}.video_format: {video_format!r} (allowed: {', '.join(VIDEO_FORMATS)})")
    fps = raw.get("video_fps", 10)
    if isinstance(fps, bool) or not isinstance(fps, int) or fps < 1:
        raise ConfigError(f"{key}.video_fps: expected an integer >= 1, got {fps!r}")
    recording = raw.get("record", "none")
    if recording not in RECORD_FORMATS:
        raise ConfigError(f"{key}.record: {recording!r} (allowed: {', '.join(RECORD_FORMATS)})")
    if recording != "none" and not record:
        raise ConfigError(f"{key}.record: {recording} records the trials the videos show; set {key}.record_images=true")
    media = MediaConfig(record_images=record, video_format=video_format, video_fps=fps, record=recording)
    lead = raw.get("event_lead_s", list(EventConfig.lead_s))
    if isinstance(lead, (str, bytes)) or not hasattr(lead, "__len__") or len(lead) != 2:
        raise ConfigError(f"{key}.event_lead_s: expected [low, high] in seconds, got {lead!r}")
    lo, hi = (_number(v, f"{key}.event_lead_s") for v in lead)
    if hi < lo:
        raise ConfigError(f"{key}.event_lead_s: expected low <= high, got {[lo, hi]}")
    events = EventConfig(lead_s=(lo, hi))
    return EvalConfig(grid=grid, loop=loop, vector=vector, labels=labels, media=media, events=events)


__all__ = [
    "EvalConfig",
    "EventConfig",
    "MediaConfig",
    "RunInfo",
    "eval_config_from_mapping",
]
