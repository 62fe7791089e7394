"""The ``eval`` config of an evaluation (media, events, the trial grid's settings) and its validated reader."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np

from movgrasp.configs import config_from_mapping
from movgrasp.errors import ConfigError
from movgrasp.rollout.grid import GridConfig, GridSettings, parse_grid
from movgrasp.rollout.labels import LabelConfig
from movgrasp.rollout.loop import LoopConfig
from movgrasp.rollout.vector import VectorConfig
from movgrasp.vocabulary import run_name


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


@dataclass(frozen=True)
class EvalSettings(GridSettings):
    """The ``eval`` mapping as ``conf/eval/default.yaml`` writes it (types only): the grid's keys
    (:class:`~movgrasp.rollout.grid.GridSettings`) and those of the loop, the workers, the labels,
    the media and the events. :func:`eval_config_from_mapping` checks the values and builds the
    :class:`EvalConfig`; ``checkpoint`` is the stages' own key, taken off before."""

    workers: int = VectorConfig.workers
    batch_size: int = VectorConfig.batch_size
    max_step_change: tuple[float, ...] = LoopConfig.max_step_change
    record_images: bool = MediaConfig.record_images
    video_format: str = MediaConfig.video_format
    video_fps: int = MediaConfig.video_fps
    record: str = MediaConfig.record
    #: The failure labels' distances and step counts (:class:`LabelConfig`'s fields); null: its defaults.
    labels: LabelConfig | None = None
    event_lead_s: tuple[float, float] = EventConfig.lead_s
    torch_threads: int = VectorConfig.torch_threads
    executor: str = VectorConfig.executor
    ray_address: str = VectorConfig.ray_address


def _positive(value: float, key: str) -> float:
    if not np.isfinite(value) or value <= 0:
        raise ConfigError(f"{key}: expected a positive number, got {value!r}")
    return value


def _checked_labels(labels: LabelConfig, key: str) -> LabelConfig:
    # Step counts >= 1, distances positive (their types checked by config_from_mapping).
    for name, value in asdict(labels).items():
        if isinstance(value, int) and value < 1:
            raise ConfigError(f"{key}.{name}: expected an integer >= 1, got {value!r}")
        if isinstance(value, float):
            _positive(value, f"{key}.{name}")
    return labels


def eval_config_from_mapping(raw: Mapping[str, Any], key: str = "eval", world: Any = None) -> EvalConfig:
    """Parse the composed ``eval`` mapping (:class:`EvalSettings`); unknown keys and bad values name their key.

    ``world`` (a :class:`movgrasp.world.WorldConfig`; default: its defaults) is the world the trials
    will run in: its ``lanes`` and ``rpm_limits`` bound the positions and speeds a task may list.
    """
    if world is None:
        from movgrasp.world.config import WorldConfig

        world = WorldConfig()
    s = config_from_mapping(EvalSettings, raw, key)
    grid = parse_grid(s.tasks, s.run_tasks, s.objects, s.seed_base, s.taught_lanes,
                      lanes_y=world.lanes, rpm_limits=world.rpm_limits)
    change = tuple(_positive(v, f"{key}.max_step_change[{i}]") for i, v in enumerate(s.max_step_change))
    loop = LoopConfig(max_step_change=change, record_images=s.record_images)
    vector = VectorConfig(workers=s.workers, batch_size=s.batch_size, torch_threads=s.torch_threads,
                          executor=s.executor, ray_address=s.ray_address).validate()
    labels = _checked_labels(LabelConfig() if s.labels is None else s.labels, f"{key}.labels")
    if s.video_format not in VIDEO_FORMATS:
        raise ConfigError(f"{key}.video_format: {s.video_format!r} (allowed: {', '.join(VIDEO_FORMATS)})")
    if s.video_fps < 1:
        raise ConfigError(f"{key}.video_fps: expected an integer >= 1, got {s.video_fps!r}")
    if s.record not in RECORD_FORMATS:
        raise ConfigError(f"{key}.record: {s.record!r} (allowed: {', '.join(RECORD_FORMATS)})")
    if s.record != "none" and not s.record_images:
        raise ConfigError(f"{key}.record: {s.record} records the trials the videos show; set {key}.record_images=true")
    media = MediaConfig(record_images=s.record_images, video_format=s.video_format, video_fps=s.video_fps, record=s.record)
    lo, hi = (_positive(v, f"{key}.event_lead_s") for v in s.event_lead_s)
    if hi < lo:
        raise ConfigError(f"{key}.event_lead_s: expected low <= high, got {[lo, hi]}")
    events = EventConfig(lead_s=(lo, hi))
    return EvalConfig(grid=grid, loop=loop, vector=vector, labels=labels, media=media, events=events)


__all__ = [
    "EvalConfig",
    "EvalSettings",
    "EventConfig",
    "MediaConfig",
    "RunInfo",
    "eval_config_from_mapping",
]
