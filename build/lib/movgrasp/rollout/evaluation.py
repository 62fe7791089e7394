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

The config is :mod:`movgrasp.rollout.eval_config`, the backends' env helpers
:mod:`movgrasp.rollout.backends`, the policies it can run
:mod:`movgrasp.rollout.policy_sources`, the per-trial summaries and metrics
:mod:`movgrasp.rollout.summaries`, and the resume cache :mod:`movgrasp.rollout.resume`.
"""

from __future__ import annotations

import functools
import hashlib
import json
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from movgrasp.errors import CheckpointError, ConfigError
from movgrasp.rollout.backends import check_objects, make_sim_env, sim_arm_facts, sim_reset_options
from movgrasp.rollout.eval_config import EvalConfig, RunInfo
from movgrasp.rollout.grid import TrialSpec, build_trials
from movgrasp.rollout.policy_sources import load_policy
from movgrasp.rollout.resume import PARTIAL_DIR, PARTIAL_VERSION, _load_batch, _save_batch
from movgrasp.rollout.summaries import ArmFacts, _row, _sha256, _write_video, compute_metrics, summarise_logs
from movgrasp.rollout.vector import TrialJob, make_batches, run_batches
from movgrasp.vocabulary import TASKS, TRIAL_COLUMNS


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
    "EvalResult",
    "evaluate_policy",
]
