"""What an evaluation keeps of its trials: per-trial summaries, ``trials.csv`` rows, the metrics and the videos."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from movgrasp.errors import ConfigError
from movgrasp.rollout.eval_config import MediaConfig, RunInfo, TRACE_INFO_KEYS
from movgrasp.rollout.grid import TrialSpec
from movgrasp.rollout.labels import LabelConfig, label_trial, returned_home
from movgrasp.rollout.loop import TrialLog
from movgrasp.vocabulary import FAILURE_LABELS, TASKS, condition_group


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


__all__ = [
    "ArmFacts",
    "compute_metrics",
    "summarise_logs",
]
