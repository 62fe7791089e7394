"""Rerun recordings (``.rrd`` files, no viewer) of raw logs, rollouts and a policy's view of a log.

Open one with the Rerun viewer (``rerun file.rrd``, any machine). Every step is on two
timelines, ``step`` (control steps) and ``time`` (seconds); the entities:

============================  ==========  ====================================================
entity                        archetype   what
============================  ==========  ====================================================
``camera/image``              Image       the camera frame of each step (uint8 RGB)
``camera/image/keypoints``    Points2D    a keypoint policy's keypoints on that frame, pixels
                                          (checkpoint given, or ``eval.record=rerun``)
``camera/image/object``       Points2D    the red object's image centroid, when visible
``joints/<j1..j4|gripper>``   Scalars     measured joints [rad], gripper [m]
``commands/<j1..j4|gripper>`` Scalars     command sent at the step
``policy/<j1..j4|gripper>``   Scalars     the policy's command teacher-forced on the log
                                          (checkpoint + raw log)
``object/position/<x|y|z>``   Scalars     the object's world position [m] (rollouts of ``evaluate``)
``belt/rpm``                  Scalars     belt speed (rollouts; raw logs: from their belt profile)
``gripper/opening``           Scalars     finger opening [m] (rollouts of ``evaluate``)
``events``                    TextLog     the outcome: ``success`` or ``failure: <label>`` at the
                                          last step (rollouts), the demonstration's set and lane
``meta``                      TextDocument  the file's meta (JSON), static
============================  ==========  ====================================================

    python -m movgrasp.analysis.rerun data/raw/slow/slow_00_A_050rpm_d00.npz            # a raw log
    python -m movgrasp.analysis.rerun results/proposed-lstm-s0/rollouts/table1-failure.npz
    python -m movgrasp.analysis.rerun models/proposed-lstm-s0/best.ckpt data/raw/slow/slow_00_A_050rpm_d00.npz

writes ``<input stem>.rrd`` beside the last input (``--out`` elsewhere). A rollout npz of
``evaluate`` holds frames and its outcome only; ``eval.record=rerun`` writes the full
recording of the same trials (joints, commands, object, belt) as ``recordings/<task>-*.rrd``.
Needs the ``rerun`` extra (``rerun-sdk``).
"""

from __future__ import annotations

import argparse
import json
import sys
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from movgrasp.errors import DataFormatError, MovgraspError

JOINT_NAMES = ("j1", "j2", "j3", "j4", "gripper")
APPLICATION_ID = "movgrasp"


@dataclass
class Trace:
    """What one recording shows; every array has one row per control step (``None``: unknown)."""

    time: np.ndarray  # float64 [T] seconds
    images: np.ndarray | None = None  # uint8 [T, H, W, 3]
    joints: np.ndarray | None = None  # float32 [T, 5]
    commands: np.ndarray | None = None  # float32 [T, 5]
    predicted: np.ndarray | None = None  # float32 [T, 5] the policy's commands, teacher-forced
    keypoints: np.ndarray | None = None  # float [T, K, 2] (x, y) in pixels
    object_pos: np.ndarray | None = None  # float64 [T, 3] m
    belt_rpm: np.ndarray | None = None  # float64 [T]
    gripper_opening: np.ndarray | None = None  # float64 [T] m
    events: list[tuple[int, str, str]] = field(default_factory=list)  # (step, level, text)
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return int(len(self.time))


def _rerun():
    from movgrasp.extras import require

    require("rerun", "rerun", "Rerun recordings")
    import rerun

    return rerun


# --------------------------------------------------------------------------- traces


def _belt_rpm_of(meta: Mapping[str, Any], time: np.ndarray) -> np.ndarray | None:
    """Belt speed at each step from a log's ``belt_profile`` (segments ``times_s``, ``rpms``) or ``belt_rpm``."""
    profile = meta.get("belt_profile")
    if isinstance(profile, Mapping) and isinstance(profile.get("rpms"), list) and isinstance(profile.get("times_s"), list):
        starts = np.asarray(profile["times_s"], dtype=np.float64)
        rpms = np.asarray(profile["rpms"], dtype=np.float64)
        if len(starts) == len(rpms) > 0:
            return rpms[np.clip(np.searchsorted(starts, time, side="right") - 1, 0, len(rpms) - 1)]
    rpm = meta.get("belt_rpm")
    return np.full(len(time), float(rpm)) if isinstance(rpm, (int, float)) and not isinstance(rpm, bool) else None


def trace_from_episode(path: str | Path) -> Trace:
    """A raw teaching log (:func:`movgrasp.data.episode.read_episode`): frames, joints, commands, belt."""
    from movgrasp.data.episode import episode_image_shape, read_episode

    episode = read_episode(path, image_shape=episode_image_shape(path))
    meta = episode.meta
    label = " ".join(f"{k} {meta[k]}" for k in ("source", "set", "lane", "belt_rpm", "object") if meta.get(k) is not None)
    return Trace(
        time=episode.timestamps, images=episode.images, joints=episode.joints, commands=episode.commands,
        belt_rpm=_belt_rpm_of(meta, episode.timestamps),
        events=[(0, "INFO", f"demonstration: {label or Path(path).name}")], meta=meta,
    )


def outcome_event(steps: int, meta: Mapping[str, Any]) -> tuple[int, str, str] | None:
    """The trial's outcome as an event at its last step: ``success`` or ``failure: <label>``."""
    if "success" not in meta:
        return None
    if meta["success"]:
        return (steps - 1, "INFO", "success")
    return (steps - 1, "WARN", f"failure: {meta.get('failure') or 'unlabelled'}")


#: Keys a rollout npz may hold besides ``images`` and ``meta``, shown when present.
ROLLOUT_ARRAYS = ("joints", "commands", "time", "belt_rpm", "object_pos", "gripper_opening")


def trace_from_rollout(path: str | Path) -> Trace:
    """A rollout npz of ``evaluate`` (``images`` + JSON ``meta``; any of :data:`ROLLOUT_ARRAYS` too)."""
    from movgrasp.data.episode import load_arrays_and_meta

    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            names = {n[:-4] for n in archive.namelist() if n.endswith(".npy")}
    except (zipfile.BadZipFile, OSError) as exc:
        raise DataFormatError(f"{path}: not an .npz archive ({exc})") from None
    for key in ("images", "meta"):
        if key not in names:
            raise DataFormatError(f"{path}: missing key '{key}' (a rollout npz holds images and meta)")
    arrays, meta = load_arrays_and_meta(path, ("images", "meta", *(k for k in ROLLOUT_ARRAYS if k in names)), str(path))
    images = arrays["images"]
    if images.dtype != np.uint8 or images.ndim != 4 or images.shape[-1] != 3:
        raise DataFormatError(f"{path}: key 'images' is {images.dtype} {list(images.shape)}, expected uint8 [T, H, W, 3]")
    steps = len(images)
    for key, value in arrays.items():
        if key != "images" and len(value) != steps:
            raise DataFormatError(f"{path}: key '{key}' has {len(value)} steps but 'images' has {steps}")
    time = arrays.get("time", np.arange(steps, dtype=np.float64) * 0.1 + 0.1)
    trace = Trace(time=np.asarray(time, dtype=np.float64), images=images, joints=arrays.get("joints"),
                  commands=arrays.get("commands"), object_pos=arrays.get("object_pos"),
                  belt_rpm=arrays.get("belt_rpm"), gripper_opening=arrays.get("gripper_opening"), meta=meta)
    event = outcome_event(steps, meta)
    trace.events = [event] if event else []
    return trace


def trace_from_trial(images: np.ndarray | None, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> Trace:
    """One trial recorded by ``evaluate``: ``arrays`` holds ``joints``, ``commands`` and
    :data:`movgrasp.rollout.eval_config.TRACE_INFO_KEYS` (``time`` is the env's clock after each step)."""
    steps = len(arrays["commands"])
    trace = Trace(
        time=np.asarray(arrays["time"], dtype=np.float64), images=None if images is None else np.asarray(images)[:steps],
        joints=np.asarray(arrays["joints"])[:steps], commands=np.asarray(arrays["commands"]),
        object_pos=np.asarray(arrays["object_pos"]), belt_rpm=np.asarray(arrays["belt_rpm"]),
        gripper_opening=np.asarray(arrays["gripper_opening"]), meta=dict(meta),
    )
    event = outcome_event(steps, meta)
    trace.events = [event] if event else []
    return trace


def policy_keypoints(policy: Any, images: np.ndarray) -> np.ndarray | None:
    """float [T, K, 2]: a keypoint encoder's keypoints (x, y) in pixels; ``None`` for other encoders.

    The encoder's spatial softmax gives coordinates in [0, 1] across the image
    (:class:`movgrasp.models.encoders.SpatialSoftmax`), read with the attention
    check's feature extraction (:mod:`movgrasp.analysis.attention`).
    """
    from movgrasp.analysis.attention import _features

    encoder = getattr(policy.model, "encoder", None)
    if encoder is None or not hasattr(encoder, "keypoint_maps"):
        return None
    unit = _features(policy, images).reshape(len(images), -1, 2)
    h, w = images.shape[1:3]
    return unit * np.array([w - 1, h - 1], dtype=np.float64)


def with_policy(trace: Trace, policy: Any, teacher_forced: bool = True) -> Trace:
    """``trace`` plus the policy's keypoints and (``teacher_forced``) its commands on the trace's frames."""
    if trace.images is None:
        raise DataFormatError("rerun: a policy's view needs the camera frames, and this trace has none")
    predicted = None
    if teacher_forced and trace.joints is not None:
        from movgrasp.analysis.attention import _teacher_forced

        predicted = _teacher_forced(policy, trace.images, trace.joints).astype(np.float32)
    return replace(trace, keypoints=policy_keypoints(policy, trace.images), predicted=predicted)


def object_pixels(images: np.ndarray) -> np.ndarray:
    """float [T, 2]: the red object's centroid (x, y) in pixels per frame; NaN when not visible."""
    from movgrasp.analysis.attention import MIN_PIXELS, object_mask

    mask = object_mask(images)
    counts = mask.sum(axis=(1, 2))
    ys, xs = np.mgrid[0 : images.shape[1], 0 : images.shape[2]]
    with np.errstate(invalid="ignore", divide="ignore"):
        x = (mask * xs).sum(axis=(1, 2)) / counts
        y = (mask * ys).sum(axis=(1, 2)) / counts
    out = np.stack([x, y], axis=1)
    out[counts < MIN_PIXELS] = np.nan
    return out


# --------------------------------------------------------------------------- writing


def write_recording(path: str | Path, trace: Trace, recording_id: str | None = None) -> Path:
    """Write ``trace`` as an ``.rrd`` file atomically; return the path.

    ``recording_id`` (default: the file's stem) is fixed, and neither wall-clock log time
    nor recording properties are stored: the same trace gives the same content (the
    file's bytes still differ, Rerun's chunk ids are random).
    """
    from movgrasp.io import atomic_path

    rr = _rerun()
    path = Path(path)
    steps = trace.steps
    step_index = np.arange(steps, dtype=np.int64)

    def indexes():
        return [rr.TimeColumn("step", sequence=step_index), rr.TimeColumn("time", duration=np.asarray(trace.time, np.float64))]

    with atomic_path(path, suffix=".rrd") as tmp:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or path.stem, send_properties=False)
        rec.set_log_time_enabled(False)
        rec.save(tmp)
        rec.log("meta", rr.TextDocument(json.dumps(trace.meta, indent=1, sort_keys=True, default=str),
                                        media_type="text/plain"), static=True)
        for group, values in (("joints", trace.joints), ("commands", trace.commands), ("policy", trace.predicted)):
            if values is None:
                continue
            values = np.asarray(values, dtype=np.float64)
            for j, name in enumerate(JOINT_NAMES[: values.shape[1]]):
                rec.send_columns(f"{group}/{name}", indexes=indexes(), columns=rr.Scalars.columns(scalars=values[:, j]))
        if trace.object_pos is not None:
            position = np.asarray(trace.object_pos, dtype=np.float64)
            for j, axis in enumerate("xyz"):
                rec.send_columns(f"object/position/{axis}", indexes=indexes(), columns=rr.Scalars.columns(scalars=position[:, j]))
        for entity, values in (("belt/rpm", trace.belt_rpm), ("gripper/opening", trace.gripper_opening)):
            if values is not None:
                rec.send_columns(entity, indexes=indexes(),
                                 columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64).reshape(-1)))
        if trace.images is not None:
            centroids = object_pixels(trace.images)
            for t in range(steps):
                rec.set_time("step", sequence=t)
                rec.set_time("time", duration=float(trace.time[t]))
                rec.log("camera/image", rr.Image(trace.images[t]))
                if trace.keypoints is not None:
                    rec.log("camera/image/keypoints", rr.Points2D(trace.keypoints[t], radii=1.5, colors=(255, 230, 0)))
                if np.isfinite(centroids[t]).all():
                    rec.log("camera/image/object", rr.Points2D(centroids[t][None], radii=2.5, colors=(0, 200, 255)))
        for step, level, text in trace.events:
            rec.set_time("step", sequence=int(step))
            rec.set_time("time", duration=float(trace.time[int(step)]))
            rec.log("events", rr.TextLog(text, level=level))
        rec.flush()
        rec.disconnect()
    return path


# --------------------------------------------------------------------------- command line


def _kind(path: Path) -> str:
    if path.suffix == ".ckpt":
        return "checkpoint"
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
    except (zipfile.BadZipFile, OSError) as exc:
        raise DataFormatError(f"{path}: neither a checkpoint (.ckpt) nor an .npz archive ({exc})") from None
    return "log" if {"joints.npy", "commands.npy", "timestamps.npy"} <= names else "rollout"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m movgrasp.analysis.rerun", description=__doc__.split("\n\n")[0])
    parser.add_argument("inputs", nargs="+", type=Path, help="a raw log, a rollout npz, or a checkpoint and a raw log")
    parser.add_argument("--out", type=Path, default=None, help="the .rrd to write (default: beside the last input)")
    args = parser.parse_args(argv)
    try:
        for path in args.inputs:
            if not path.is_file():
                raise DataFormatError(f"{path}: no such file")
        kinds = [_kind(p) for p in args.inputs]
        if kinds == ["log"]:
            trace = trace_from_episode(args.inputs[0])
        elif kinds == ["rollout"]:
            trace = trace_from_rollout(args.inputs[0])
        elif kinds == ["checkpoint", "log"]:
            from movgrasp.models import Policy

            trace = with_policy(trace_from_episode(args.inputs[1]), Policy.from_checkpoint(args.inputs[0]))
        else:
            raise DataFormatError(
                f"rerun: got {' + '.join(kinds)}; give a raw log, a rollout npz, or a checkpoint and a raw log"
            )
        out = args.out or args.inputs[-1].with_suffix(".rrd")
        write_recording(out, trace)
    except MovgraspError as exc:
        print(f"movgrasp rerun: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    print(f"rerun: {out} ({trace.steps} steps)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
