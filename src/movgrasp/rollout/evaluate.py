"""Evaluate one policy checkpoint in the twin over the configured tasks (paper section V).

:func:`evaluate_policy` builds the trial grid (:mod:`movgrasp.rollout.grid`), runs every
trial in closed loop, lock-step batched over worker processes
(:mod:`movgrasp.rollout.vector`), labels each failure (:mod:`movgrasp.rollout.labels`)
and writes into ``out_dir``:

``trials.csv``        one row per trial, the trials contract's columns (:data:`~movgrasp.vocabulary.TRIAL_COLUMNS`)
``metrics.json``      success per condition group (taught/untaught x fixed/step/random),
                      per Table I cell, per task, per object, and the share of each failure label
``videos/``           ``<task>-success.gif`` and ``<task>-failure.gif`` (the first of each, in grid order)
``rollouts/*.npz``    the same trials' camera frames: ``images`` uint8 [T, 64, 128, 3] and
                      ``meta`` (JSON: task, condition, lane, object, trial, trial_seed, success, failure)
``recordings/*.rrd``  with ``eval.record=rerun`` only: the same trials as Rerun recordings (frames,
                      keypoints, joints, commands, object position, belt speed, outcome;
                      :mod:`movgrasp.analysis.rerun`)

Every file is written atomically. The run is resumable: each finished batch is kept in
``out_dir/.partial/`` under a fingerprint of the checkpoint, the config and the world;
a re-run after an interruption skips the finished batches, and the final files equal an
uninterrupted run's. ``.partial/`` is removed once everything is written.

Before any trial runs, the inputs are checked (missing checkpoint, a checkpoint whose
camera size or joint count differs from the world's, unknown names, zero trials), so a
bad input never leaves a partial ``trials.csv``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import shutil
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from movgrasp.errors import CheckpointError, ConfigError
from movgrasp.rollout.grid import (
    GridConfig,
    TrialSpec,
    build_trials,
    condition_group,
    parse_grid,
)
from movgrasp.rollout.labels import LabelConfig, label_trial, returned_home
from movgrasp.rollout.loop import LoopConfig, TrialLog
from movgrasp.rollout.vector import TrialJob, VectorConfig, make_batches, run_batches
from movgrasp.vocabulary import FAILURE_LABELS, TASKS, TAUGHT_LANES, TRIAL_COLUMNS, run_name

VIDEO_FORMATS = ("gif", "mp4")
#: ``eval.record``: recordings written beside the videos, of the same trials (``none``: videos only).
RECORD_FORMATS = ("none", "rerun")
#: What a recording keeps of a trial besides its frames: the loop's arrays and these ``info`` entries.
TRACE_INFO_KEYS = ("time", "belt_rpm", "object_pos", "gripper_opening")
PARTIAL_DIR = ".partial"
#: Bump when a change here changes what a finished batch holds (invalidates .partial/).
#: 2: ``Policy.step`` became batch-invariant (other bits than version 1's batches).
PARTIAL_VERSION = 2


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


def eval_config_from_mapping(raw: Mapping[str, Any], key: str = "eval") -> EvalConfig:
    """Parse the composed ``eval`` mapping; unknown keys and bad values name their key."""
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


# --------------------------------------------------------------------------- the twin


def check_objects(grid: GridConfig, known: Sequence[str]) -> None:
    """Every object of the catalogue must exist in the world."""
    for name in grid.objects:
        if name not in known:
            raise ConfigError(f"eval.objects: unknown object {name!r} (the world has: {', '.join(sorted(known))})")


def make_sim_env(world: Any, episode_steps: int) -> Any:
    """One twin env for ``episode_steps``-step episodes, rendering the training camera.

    Picklable as ``functools.partial(make_sim_env, world)`` (the worker passes the steps).
    """
    import dataclasses

    from movgrasp.world import ConveyorGraspEnv

    return ConveyorGraspEnv(dataclasses.replace(world, episode_steps=int(episode_steps)), render_mode="rgb_array")


def _event_rng(trial: TrialSpec) -> np.random.Generator:
    # A stable integer mix of the trial seed (never Python's hash()).
    return np.random.default_rng([trial.trial_seed, zlib.crc32(b"eval-event")])


def sim_reset_options(trial: TrialSpec, world: Any, events: "EventConfig") -> dict[str, Any]:
    """``env.reset`` options of one trial: lane, seeded belt profile, object, event.

    Disturbances (paper section V-C) happen a seeded time in ``events.lead_s`` before the
    object would reach the robot at the profile's first speed: ``lane_push`` pushes it to
    another lane (seeded), ``take_off_put_back`` lifts it off and puts it back at the
    start position upstream. ``roll`` launches it across the belt (sections V-E, V-F).
    """
    from movgrasp.world import BeltProfile

    profile = BeltProfile.from_condition(
        trial.condition,
        trial.trial_seed,
        rpm_range=tuple(world.rpm_range),
        segment_s=tuple(world.random_segment_s),
        step_before_arrival_s=tuple(world.step_before_arrival_s),
    )
    event: dict[str, Any] | None = None
    if trial.event in ("lane_push", "take_off_put_back"):
        rng = _event_rng(trial)
        arrival = (world.reach_x_m - world.object_start_x_m) / world.belt_speed(profile.rpms[0])
        time_s = round(max(arrival - float(rng.uniform(*events.lead_s)), world.control_dt_s), 6)
        if trial.event == "lane_push":
            others = [lane for lane in sorted(world.lanes) if lane != trial.lane]
            event = {"kind": "push", "time_s": time_s, "to_lane": others[int(rng.integers(len(others)))]}
        else:
            event = {"kind": "relocate", "time_s": time_s}
    elif trial.event == "roll":
        event = {"kind": "roll"}
    return {"lane": trial.lane, "profile": profile, "object": trial.object, "event": event}


# --------------------------------------------------------------------------- the real arm


def hardware_reset_options(trial: TrialSpec) -> dict[str, Any]:
    """``env.reset`` options of one trial on the real arm (``robot.backend=hardware``).

    What the operator is asked to set up: lane, belt condition (e.g. ``fixed-50``),
    object and event; running the belt and the disturbance is theirs. The task and trial
    index go along for the operator's prompt and judgement.
    """
    return {"lane": trial.lane, "profile": trial.condition, "object": trial.object, "event": trial.event,
            "task": trial.task, "trial": trial.trial}


def hardware_arm_facts(env: Any) -> ArmFacts:
    """The gripper's open and closed ends from the env's (calibrated) action space.

    The operator labels failures on hardware (:func:`summarise_logs`), so the belt
    direction is only nominal: the twin's, along +x.
    """
    from movgrasp.rollout.loop import command_limits

    low, high = command_limits(env)
    return ArmFacts(gripper_open=float(high[4]), gripper_closed=float(low[4]), belt_direction=(1.0, 0.0, 0.0))


class IdealPolicy:
    """The world's ground-truth controller (``movgrasp.teleop.ideal``) behind :class:`PolicyLike`.

    It reads the simulator's state (``observe_info``), never the camera: the ceiling of
    the twin, and a policy for testing the loop before any model is trained.
    """

    def __init__(self, config: Any = None) -> None:
        self.config = config
        self.controllers: list[Any] = []
        self.infos: list[Mapping[str, Any]] = []

    def bind_envs(self, envs: Sequence[Any]) -> None:
        from movgrasp.teleop.ideal import IdealController

        self.controllers = [IdealController.for_env(env, self.config) for env in envs]

    def reset(self, batch_size: int = 1) -> None:
        if len(self.controllers) != batch_size:
            raise ConfigError("IdealPolicy: bind_envs must be called with one env per trial before reset")
        for controller in self.controllers:
            controller.reset()

    def observe_info(self, infos: Sequence[Mapping[str, Any]]) -> None:
        self.infos = list(infos)

    def step(self, image: np.ndarray, joints: np.ndarray) -> np.ndarray:
        batched = np.asarray(joints).ndim == 2
        joints_b = np.asarray(joints).reshape(len(self.controllers), -1)
        images_b = np.asarray(image).reshape(len(self.controllers), *np.asarray(image).shape[-3:])
        out = np.stack([
            c.act({"image": im, "joints": j}, info)
            for c, im, j, info in zip(self.controllers, images_b, joints_b, self.infos)
        ]).astype(np.float32)
        return out if batched else out[0]


def load_policy(path: str) -> Any:
    """The policy of a checkpoint (picklable factory: ``functools.partial(load_policy, path)``)."""
    from movgrasp.models import Policy

    return Policy.from_checkpoint(path)


# --------------------------------------------------------------------------- summaries


@dataclass(frozen=True)
class ArmFacts:
    """What labelling needs to know about the arm and the belt (read from the env)."""

    gripper_open: float
    gripper_closed: float
    belt_direction: tuple[float, float, float]


def _fmt_time(value: float | None) -> str:
    return "" if value is None else f"{value:.3f}"


def summarise_logs(
    logs: list[TrialLog], labels: LabelConfig, arm: ArmFacts, keep_media: bool, keep_trace: bool = False
) -> list[dict[str, Any]]:
    """Per trial: the trials row, diagnostics, and (first success / failure per task) frames.

    With ``keep_trace`` those trials also keep their joints, commands and
    :data:`TRACE_INFO_KEYS` (``summary["trace"]``) for their recordings.

    A trial whose env gave its own failure label (``info["failure"]``: the operator's
    judgement on hardware, where no object state is known) keeps it; every other trial
    is labelled from its recorded state (:func:`movgrasp.rollout.labels.label_trial`).
    """
    out: list[dict[str, Any]] = []
    kept: set[tuple[str, bool]] = set()
    for log in logs:
        if "failure" in log.info:  # judged by the env: the operator, on hardware
            success = log.success
            failure = "" if success else ("nan_action" if log.nan_action else str(log.info["failure"][-1]))
            grasp_time, offset, distance = None, None, None
        else:
            outcome = label_trial(
                log.info | {"commands": log.commands}, log.success, arm.gripper_open, arm.gripper_closed,
                arm.belt_direction, labels, log.nan_action,
            )
            success, failure = outcome.success, outcome.failure
            grasp_time = float(log.info["time"][outcome.grasp_step]) if outcome.success and outcome.grasp_step is not None else None
            offset, distance = outcome.along_belt_offset, outcome.min_distance
        summary = {
            "success": int(success),
            "failure": failure,
            "grasp_time": _fmt_time(grasp_time),
            "episode_time": _fmt_time(log.episode_time),
            "close_offset_m": offset,
            "min_distance_m": distance,
            "returned_home": returned_home(log.joints, labels),
            "steps": log.steps,
        }
        media_key = (log.meta["task"], success)
        if keep_media and log.images is not None and media_key not in kept:
            kept.add(media_key)
            summary["images"] = log.images
            if keep_trace:
                summary["trace"] = {"joints": log.joints, "commands": log.commands,
                                    **{k: log.info[k] for k in TRACE_INFO_KEYS}}
        out.append(summary)
    return out


def sim_arm_facts(env: Any) -> ArmFacts:
    """The twin's gripper ends and belt direction, read from the env (its MJCF), not repeated.

    The gripper command is the finger travel (pad gap = 0.040 + 2 x, world env docstring):
    the actuator's upper bound is fully open, the lower bound closed past contact. The
    belt direction is that of the belt geom's surface velocity after a reset.
    """
    from movgrasp.rollout.loop import command_limits

    low, high = command_limits(env)
    base = env.unwrapped
    base.reset(seed=0)
    velocity = np.asarray(base.model.geom_surfacevel[base.model.geom("belt").id][:3], dtype=np.float64)
    if not np.linalg.norm(velocity) > 0:
        raise ConfigError(f"{type(base).__name__}: the belt does not move after reset; cannot tell its direction")
    direction = velocity / np.linalg.norm(velocity)
    return ArmFacts(gripper_open=float(high[4]), gripper_closed=float(low[4]),
                    belt_direction=tuple(float(v) for v in direction))


# --------------------------------------------------------------------------- files


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _row(run: RunInfo, trial: TrialSpec, summary: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "method": run.method, "model": run.model, "seed": run.seed, "task": trial.task,
        "condition": trial.condition, "lane": trial.lane, "positions": trial.positions, "object": trial.object,
        "trial": trial.trial, "trial_seed": trial.trial_seed, "success": summary["success"],
        "failure": summary["failure"], "grasp_time": summary["grasp_time"],
        "episode_time": summary["episode_time"], "backend": run.backend,
    }


def _rate(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    s = sum(int(r["success"]) for r in rows)
    return {"trials": n, "successes": s, "rate": (s / n) if n else None}


def _failures(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    failed = [r for r in rows if not int(r["success"])]
    counts = {label: sum(1 for r in failed if r["failure"] == label) for label in FAILURE_LABELS}
    return {
        "counts": counts,
        "share_of_failures": {k: (v / len(failed) if failed else None) for k, v in counts.items()},
    }


def compute_metrics(
    rows: Sequence[Mapping[str, Any]], extras: Sequence[Mapping[str, Any]], run: RunInfo, checkpoint_sha: str
) -> dict[str, Any]:
    """``metrics.json``: success per condition group, cell, task and object; failure shares."""
    metrics: dict[str, Any] = {
        "run": run.name, "method": run.method, "model": run.model, "seed": run.seed, "backend": run.backend,
        "checkpoint_sha256": checkpoint_sha, "overall": _rate(rows), "failures": _failures(rows), "tasks": {},
    }
    for task in TASKS:
        task_rows = [r for r in rows if r["task"] == task]
        if not task_rows:
            continue
        entry: dict[str, Any] = _rate(task_rows) | {"failures": _failures(task_rows)}
        groups = {}
        for positions in ("taught", "untaught"):
            for group in ("fixed", "step", "random"):
                sel = [r for r in task_rows if r["positions"] == positions and condition_group(r["condition"]) == group]
                if sel:
                    groups[f"{positions}/{group}"] = _rate(sel)
        entry["groups"] = groups
        entry["conditions"] = {
            c: {p: _rate([r for r in task_rows if r["condition"] == c and r["positions"] == p])
                for p in ("taught", "untaught") if any(r["condition"] == c and r["positions"] == p for r in task_rows)}
            for c in dict.fromkeys(r["condition"] for r in task_rows)
        }
        entry["cells"] = {
            f"{c}/{lane}": _rate([r for r in task_rows if r["condition"] == c and r["lane"] == lane])
            for c, lane in dict.fromkeys((r["condition"], r["lane"]) for r in task_rows)
        }
        entry["objects"] = {o: _rate([r for r in task_rows if r["object"] == o]) for o in dict.fromkeys(r["object"] for r in task_rows)}
        if task == "disturbance":
            sel = [e for r, e in zip(rows, extras) if r["task"] == task]
            entry["returned_home"] = {"trials": len(sel), "count": sum(1 for e in sel if e["returned_home"])}
        metrics["tasks"][task] = entry
    return metrics


def _write_video(path: Path, images: np.ndarray, media: MediaConfig) -> None:
    import imageio.v2 as imageio

    from movgrasp.io import atomic_path

    frames = np.repeat(np.repeat(images, media.video_scale, axis=1), media.video_scale, axis=2)
    with atomic_path(path) as tmp:
        if media.video_format == "gif":
            imageio.mimsave(tmp, list(frames), format="GIF", duration=1000.0 / media.video_fps, loop=0)
        else:
            try:
                imageio.mimsave(tmp, list(frames), format="FFMPEG", fps=media.video_fps)
            except Exception as exc:  # a missing ffmpeg plugin
                raise ConfigError(
                    f"eval.video_format: mp4 needs imageio's ffmpeg plugin (pip install imageio-ffmpeg); "
                    f"use gif instead ({' '.join(str(exc).split())[:120]})"
                ) from None


# --------------------------------------------------------------------------- the entry


@dataclass
class EvalResult:
    """What :func:`evaluate_policy` wrote and measured."""

    out_dir: Path
    rows: list[dict[str, Any]]
    metrics: dict[str, Any]
    videos: list[Path] = field(default_factory=list)
    rollouts: list[Path] = field(default_factory=list)
    recordings: list[Path] = field(default_factory=list)
    batches_run: int = 0
    batches_resumed: int = 0


def _partial_paths(partial: Path, fingerprint: str, key: int) -> tuple[Path, Path]:
    stem = f"{fingerprint[:16]}-{key:05d}"
    return partial / f"{stem}.json", partial / f"{stem}.npz"


def _save_batch(partial: Path, fingerprint: str, key: int, summaries: list[dict[str, Any]]) -> None:
    from movgrasp.io import save_npz, write_json

    json_path, npz_path = _partial_paths(partial, fingerprint, key)
    media = {f"images_{i}": s["images"] for i, s in enumerate(summaries) if "images" in s}
    for i, s in enumerate(summaries):
        media.update({f"trace_{i}_{name}": value for name, value in s.get("trace", {}).items()})
    if media:
        save_npz(npz_path, compress=True, **media)
    plain = [{k: v for k, v in s.items() if k not in ("images", "trace")} for s in summaries]
    write_json(json_path, {"fingerprint": fingerprint, "batch": key, "summaries": plain, "media": sorted(media)})


def _load_batch(partial: Path, fingerprint: str, key: int, size: int) -> list[dict[str, Any]] | None:
    json_path, npz_path = _partial_paths(partial, fingerprint, key)
    if not json_path.is_file():
        return None
    try:
        data = json.loads(json_path.read_text(encoding="utf-8"))
        summaries = data["summaries"]
        if data.get("fingerprint") != fingerprint or len(summaries) != size:
            return None
        if data["media"]:
            with np.load(npz_path, allow_pickle=False) as npz:
                for name in data["media"]:
                    kind, index, *rest = name.split("_", 2)
                    if kind == "trace":
                        summaries[int(index)].setdefault("trace", {})[rest[0]] = npz[name]
                    else:
                        summaries[int(index)]["images"] = npz[name]
    except (OSError, ValueError, KeyError, json.JSONDecodeError):
        return None  # an unreadable leftover: run that batch again
    return summaries


def evaluate_policy(
    checkpoint: str | Path | None,
    out_dir: str | Path,
    cfg: EvalConfig,
    world: Any,
    run: RunInfo,
    progress: Callable[[int], None] | None = None,
    policy_factory: Callable[[], Any] | None = None,
    env_factory: Callable[[], Any] | None = None,
    reset_options: Callable[[TrialSpec], Mapping[str, Any]] | None = None,
    arm_facts: Callable[[Any], ArmFacts] | None = None,
    fingerprint_extra: Mapping[str, Any] | None = None,
) -> EvalResult:
    """Evaluate the policy in ``checkpoint`` over ``cfg``'s tasks; write ``out_dir``'s files.

    ``world`` is the twin's :class:`movgrasp.world.WorldConfig`. ``progress(n)`` is
    called once with 0 when the inputs have been checked, then with the number of
    trials each finished (or resumed) batch adds.
    ``policy_factory`` / ``env_factory`` / ``reset_options`` replace the checkpoint's
    policy, the twin env and its reset options (another backend, or a ground-truth
    controller); factories must be picklable when ``cfg.vector.workers > 0``.
    """
    out_dir = Path(out_dir)
    if checkpoint is None:
        if policy_factory is None:
            raise ConfigError("evaluate: give a checkpoint or a policy factory")
    else:
        checkpoint = Path(checkpoint)
        if not checkpoint.is_file():
            raise CheckpointError(f"{checkpoint}: checkpoint not found (run the 'train' stage first: dvc repro train)")
    trials = build_trials(cfg.grid)
    if cfg.media.record == "rerun":
        from movgrasp.extras import require

        require("rerun", "rerun", "eval.record=rerun")  # a missing extra stops the run before any trial
    env_factory = env_factory or functools.partial(make_sim_env, world)
    reset_options = reset_options or functools.partial(sim_reset_options, world=world, events=cfg.events)
    env = env_factory(trials[0].episode_steps)
    try:
        from movgrasp.world.objects import OBJECTS

        check_objects(cfg.grid, list(OBJECTS))
        arm = arm_facts(env) if arm_facts else sim_arm_facts(env)
        image_shape = tuple(env.observation_space["image"].shape)
        joint_dim = int(env.observation_space["joints"].shape[0])
        cfg.loop.validate(int(np.asarray(env.action_space.low).shape[0]))
    finally:
        close = getattr(env, "close", None)
        if close is not None:
            close()
    if policy_factory is None:
        policy = load_policy(str(checkpoint))
        if tuple(policy.image_shape) != image_shape:
            raise CheckpointError(
                f"{checkpoint}: the policy reads {tuple(policy.image_shape)} camera frames, the world renders {image_shape}"
            )
        if int(policy.joint_dim) != joint_dim:
            raise CheckpointError(f"{checkpoint}: the policy has {policy.joint_dim} joints, the world's arm {joint_dim}")
        for key, got, want in (("name", policy.name, run.model), ("method", policy.method, run.method)):
            if got != want:  # e.g. another run's file copied into this run's folder
                raise CheckpointError(
                    f"{checkpoint}: key 'movgrasp.{key}' is {got!r} but this run is {run.name} ({key} {want!r}); "
                    "refused: the checkpoint belongs to another model or method"
                )
        del policy
        policy_factory = functools.partial(load_policy, str(checkpoint))
    jobs = [TrialJob(t.trial_seed, reset_options(t), t.episode_steps, {"task": t.task}) for t in trials]
    batches = make_batches(jobs, cfg.vector.batch_size)
    checkpoint_sha = _sha256(checkpoint) if checkpoint is not None else "none"
    world_dict = world.to_dict() if hasattr(world, "to_dict") else repr(world)
    fingerprint = hashlib.sha256(
        json.dumps(
            {"version": PARTIAL_VERSION, "checkpoint": checkpoint_sha, "eval": cfg.to_dict(),
             "batch_size": cfg.vector.batch_size, "world": world_dict, "run": asdict(run),
             "extra": dict(fingerprint_extra or {})},
            sort_keys=True, default=str,
        ).encode()
    ).hexdigest()
    partial = out_dir / PARTIAL_DIR
    summaries: dict[int, list[dict[str, Any]]] = {}
    resumed = 0
    if progress:
        progress(0)  # the inputs are valid: trials start now
    for key, batch in enumerate(batches):
        loaded = _load_batch(partial, fingerprint, key, len(batch))
        if loaded is not None:
            summaries[key] = loaded
            resumed += 1
            if progress:
                progress(len(batch))
    todo = {key: [jobs[i] for i in batch] for key, batch in enumerate(batches) if key not in summaries}
    summarise = functools.partial(summarise_logs, labels=cfg.labels, arm=arm, keep_media=cfg.media.record_images,
                                  keep_trace=cfg.media.record == "rerun")
    for key, result in run_batches(todo, policy_factory, env_factory, summarise, cfg.loop, cfg.vector):
        _save_batch(partial, fingerprint, key, result)
        summaries[key] = result
        if progress:
            progress(len(todo[key]))
    ordered: list[dict[str, Any]] = [None] * len(trials)  # type: ignore[list-item]
    for key, batch in enumerate(batches):
        for i, summary in zip(batch, summaries[key]):
            ordered[i] = summary
    rows = [_row(run, trial, s) for trial, s in zip(trials, ordered)]
    metrics = compute_metrics(rows, ordered, run, checkpoint_sha)
    result = EvalResult(out_dir, rows, metrics, batches_run=len(todo), batches_resumed=resumed)
    _write_outputs(result, trials, ordered, cfg, checkpoint)
    shutil.rmtree(partial, ignore_errors=True)
    return result


def _write_recording(path: Path, summary: Mapping[str, Any], meta: Mapping[str, Any], policy: Any) -> None:
    """One trial's Rerun recording (:mod:`movgrasp.analysis.rerun`), with the policy's keypoints if it has them."""
    from movgrasp.analysis.rerun import policy_keypoints, trace_from_trial, write_recording

    trace = trace_from_trial(summary.get("images"), summary["trace"], meta)
    if policy is not None and trace.images is not None:
        trace.keypoints = policy_keypoints(policy, trace.images)
    write_recording(path, trace)


def _write_outputs(
    result: EvalResult, trials: Sequence[TrialSpec], summaries: Sequence[Mapping[str, Any]], cfg: EvalConfig,
    checkpoint: Path | None = None,
) -> None:
    import pandas as pd

    from movgrasp.io import save_npz, write_csv, write_json

    out_dir = result.out_dir
    policy = load_policy(str(checkpoint)) if cfg.media.record == "rerun" and checkpoint is not None else None
    if cfg.media.record_images:
        for task in TASKS:
            for success in (True, False):
                found = next(
                    (i for i, (t, s) in enumerate(zip(trials, summaries))
                     if t.task == task and bool(s["success"]) == success and "images" in s),
                    None,
                )
                if found is None:
                    continue
                trial, summary = trials[found], summaries[found]
                tag = f"{task}-{'success' if success else 'failure'}"
                video = out_dir / "videos" / f"{tag}.{cfg.media.video_format}"
                _write_video(video, summary["images"], cfg.media)
                meta = trial.to_dict() | {"success": bool(summary["success"]), "failure": summary["failure"]}
                npz = out_dir / "rollouts" / f"{tag}.npz"
                save_npz(npz, images=np.asarray(summary["images"], dtype=np.uint8),
                         meta=np.array(json.dumps(meta, sort_keys=True)))
                result.videos.append(video)
                result.rollouts.append(npz)
                if cfg.media.record == "rerun" and "trace" in summary:
                    recording = out_dir / "recordings" / f"{tag}.rrd"
                    _write_recording(recording, summary, meta, policy)
                    result.recordings.append(recording)
    write_json(out_dir / "metrics.json", result.metrics)
    # trials.csv last: its presence means the run is complete.
    write_csv(out_dir / "trials.csv", pd.DataFrame(result.rows, columns=list(TRIAL_COLUMNS)))


__all__ = [
    "ArmFacts", "EvalConfig", "EvalResult", "EventConfig", "IdealPolicy", "MediaConfig", "RunInfo",
    "compute_metrics", "eval_config_from_mapping", "evaluate_policy", "hardware_arm_facts", "hardware_reset_options",
    "load_policy", "make_sim_env", "sim_arm_facts", "sim_reset_options", "summarise_logs",
]
