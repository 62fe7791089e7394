"""The pipeline's stages: teaching logs, augmentation, training, evaluation, ``dvc repro``.

``augment_s``        3 teaching logs of 140 steps -> the ``proposed`` dataset as params.yaml builds it
                     (paper III-A, IV-B: ratios 1, 1.5, 2 x delays 0, +10, +20, 27 sequences;
                     this project's design adds its speed-change sequences): read the logs
                     (:func:`load_sources`), build (:func:`build_dataset`) and write the ``.npz``
                     (:func:`save_dataset`), as the ``augment`` stage does for one dataset
``train_epoch_s``    one full-batch epoch of the paper config's proposed-lstm outside
                     Lightning's loop: gather, forward with input noise and feedback mixing,
                     backward, Adam step, and the validation pass on ``test``
``train_total_s``    :func:`movgrasp.models.train_model` end to end with the paper's ``train``
                     settings (600 epochs, checkpoints, metrics files)
``eval_grid_s``      :func:`movgrasp.rollout.evaluation.evaluate_policy` on the Table I grid
                     (8 conditions x 5 lanes x 20 trials = 800 episodes) with the paper's
                     ``eval`` settings (workers, batch size, videos)
``lockstep``         the same B trials run one at a time (``run_trial``) and in lock-step
                     (``run_lockstep``, one batched policy call per step), in one process
``repro_noop_s``     a second ``dvc repro`` with nothing changed, in a repository whose
                     pipeline is up to date (``dvc status`` clean)
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from benchmarks import repeat, summarize
from movgrasp.data.augmentation import AugmentConfig
from movgrasp.data.building import build_dataset, load_sources
from movgrasp.data.dataset import save_dataset
from movgrasp.data.episode import write_episode
from movgrasp.models import ModelConfig, TrainConfig, TrainerConfig
from movgrasp.rollout.loop import LoopConfig, run_trial
from movgrasp.rollout.vector import TrialJob, run_lockstep
from movgrasp.teleop.operator import OperatorConfig, ScriptedOperator
from movgrasp.teleop.record import run_episode
from movgrasp.world import BeltProfile, ConveyorGraspEnv

from benchmarks.world import EPISODE_SEED, trial_options


# --------------------------------------------------------------------------- teaching logs


def source_logs(repo: Path, workdir: Path, env: ConveyorGraspEnv, operator: OperatorConfig,
                lanes: Sequence[str] = ("A", "C", "E"), rpm: float = 50.0) -> dict[str, Any]:
    """The ``slow`` set: the repository's ``data/raw/slow`` when taught, else taught here.

    Here: the careful operator in the twin, one log per lane at ``rpm`` (first attempts,
    kept whatever their outcome: augmentation does not read success). Returns the folder,
    where it came from and the teaching time per log.
    """
    folder = repo / "data" / "raw" / "slow"
    if folder.is_dir() and len(list(folder.glob("*.npz"))) >= len(lanes):
        return {"folder": folder, "provenance": f"{folder} (taught by the pipeline)"}
    folder = workdir / "raw" / "slow"
    folder.mkdir(parents=True, exist_ok=True)
    scripted = ScriptedOperator.for_env(env, operator)
    times, successes = [], 0
    for i, lane in enumerate(lanes):
        start = time.perf_counter()
        episode, outcome = run_episode(env, scripted, lane=lane, profile=BeltProfile.fixed(rpm),
                                       object_name="red_cylinder", delay_steps=0, seed=i)
        times.append(time.perf_counter() - start)
        successes += int(outcome["success"])
        episode.meta = {"source": "sim", "set": "slow", "index": i, "lane": lane, "belt_rpm": rpm,
                        "fps": round(1.0 / env.config.control_dt_s, 6), "seed": i, "version": 1}
        write_episode(folder / f"slow_{i:02d}_{lane}_{rpm:03.0f}rpm_d00.npz", episode)
    return {"folder": folder, "provenance": f"taught here by the careful operator ({successes}/{len(lanes)} grasped)",
            "teach_episode_s": summarize(times)}


# --------------------------------------------------------------------------- augmentation


def bench_augment(folder: Path, out_dir: Path, cfg: AugmentConfig, repeats: int) -> dict[str, Any]:
    """``augment_s`` (read + build + write ``proposed``); also writes ``test`` for validation."""
    out_dir.mkdir(parents=True, exist_ok=True)
    sequences = {}

    def once() -> None:
        sources = load_sources(folder, key="augment.proposed")
        ds = build_dataset("proposed", cfg.proposed, sources, cfg.length, cfg.crop_delayed_tail, cfg.fps)
        save_dataset(out_dir / "proposed.npz", ds)
        sequences["proposed"] = (len(sources.lengths), len(ds))

    stat = summarize(repeat(once, repeats, warmup=1))
    sources = load_sources(folder, key="augment.test")
    save_dataset(out_dir / "test.npz", build_dataset("test", cfg.test, sources, cfg.length, cfg.crop_delayed_tail, cfg.fps))
    stat["sources"], stat["sequences"] = sequences["proposed"]
    return stat


# --------------------------------------------------------------------------- training


def bench_train_epoch(train_path: Path, val_path: Path, model_cfg: ModelConfig, train_cfg: TrainConfig,
                      epochs: int, warmup: int = 2, seed: int = 0) -> dict[str, Any]:
    """``train_epoch_s``: full-batch epochs (train step + validation) timed one by one."""
    import pytorch_lightning as pl
    import torch

    from movgrasp.models.datamodule import SequenceDataModule, fit_normalizer, read_training_dataset
    from movgrasp.models.lightning_module import MotionLightningModule

    torch.set_flush_denormal(True)
    train_ds = read_training_dataset(train_path, model_cfg, "models.lstm")
    val_ds = read_training_dataset(val_path, model_cfg, "models.lstm")
    pl.seed_everything(seed, verbose=False)
    module = MotionLightningModule(model_cfg, train_cfg, fit_normalizer(train_ds, train_cfg),
                                   name="lstm", method="proposed", seed=seed)
    data = SequenceDataModule(train_ds, val_ds, train_cfg)
    optimizer = module.configure_optimizers()
    train_loader, val_loader = data.train_dataloader(), data.val_dataloader()

    def epoch() -> None:
        module.train()
        for batch in train_loader:
            loss = module.losses(batch, train=True)["loss"]
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        module.eval()
        with torch.no_grad():
            for batch in val_loader:
                module.losses(batch, train=False)

    stat = summarize(repeat(epoch, epochs, warmup=warmup))
    stat["sequences"] = len(train_ds)
    stat["steps"] = train_ds.length
    return stat


def bench_train_total(train_path: Path, val_path: Path, out_dir: Path, model_cfg: ModelConfig,
                      train_cfg: TrainConfig, trainer_cfg: TrainerConfig, seed: int = 0) -> dict[str, Any]:
    """``train_total_s``: one :func:`train_model` run from scratch into ``out_dir``."""
    import logging

    from movgrasp.models import train_model

    for name in ("pytorch_lightning", "lightning_fabric", "lightning"):
        logging.getLogger(name).setLevel(logging.WARNING)
    if out_dir.exists():
        shutil.rmtree(out_dir)
    start = time.perf_counter()
    metrics = train_model(name="lstm", method="proposed", seed=seed, model_cfg=model_cfg,
                          train_cfg=dataclasses.replace(train_cfg, resume=False), trainer_cfg=trainer_cfg,
                          train_path=train_path, val_path=val_path, out_dir=out_dir)
    elapsed = time.perf_counter() - start
    stat = summarize([elapsed])
    stat["epochs"] = int(train_cfg.max_epochs)
    stat["val_loss"] = round(float(metrics["val_loss"]), 6)
    stat["checkpoint"] = str(out_dir / "best.ckpt")
    return stat


# --------------------------------------------------------------------------- evaluation


def bench_lockstep(make_env, policy: Any, trials: int, steps: int, loop: LoopConfig, repeats: int = 1) -> dict[str, Any]:
    """The same ``trials`` trials one at a time and in lock-step (one process, one thread).

    The two are interleaved ``repeats`` times (so a change of machine load hits both);
    ``speedup`` is the ratio of their medians. A trial does not depend on its batch
    (``Policy.step`` is batch-invariant), so ``same_successes`` and ``same_commands``
    (every sent command equal, bit for bit) must both be true.
    """
    envs = [make_env(steps) for _ in range(trials)]
    jobs = [TrialJob(EPISODE_SEED + i, trial_options(i), steps, {"task": "table1"}) for i in range(trials)]
    single_s, batched_s = [], []
    try:
        for env, job in zip(envs, jobs):  # warm-up: each env's renderer is made on its first frame
            env.reset(seed=job.seed, options=dict(job.options))
        run_trial(envs[0], policy, jobs[0].seed, jobs[0].options, steps, loop)
        for _ in range(repeats):
            start = time.perf_counter()
            single = [run_trial(envs[0], policy, j.seed, j.options, j.steps, loop) for j in jobs]
            single_s.append(time.perf_counter() - start)
            start = time.perf_counter()
            batched = run_lockstep(envs, policy, jobs, loop)
            batched_s.append(time.perf_counter() - start)
    finally:
        for env in envs:
            env.close()
    one, lock = summarize(single_s), summarize(batched_s)
    return {
        "trials": trials,
        "steps": steps,
        "one_at_a_time_s": one["median"],
        "lockstep_s": lock["median"],
        "one_at_a_time": one,
        "lockstep": lock,
        "speedup": round(one["median"] / lock["median"], 4),
        "same_successes": [s.success for s in single] == [b.success for b in batched],
        "same_commands": all(np.array_equal(s.commands, b.commands) for s, b in zip(single, batched)),
    }


def bench_eval_grid(checkpoint: Path, eval_raw: dict[str, Any], world: Any, out_dir: Path) -> dict[str, Any]:
    """``eval_grid_s``: the Table I task of ``eval_raw`` (the composed ``eval`` mapping)."""
    from movgrasp.rollout.eval_config import RunInfo, eval_config_from_mapping
    from movgrasp.rollout.evaluation import evaluate_policy
    from movgrasp.rollout.grid import build_trials

    raw = {k: v for k, v in eval_raw.items() if k != "checkpoint"}
    raw["run_tasks"] = ["table1"]
    cfg = eval_config_from_mapping(raw)
    trials = len(build_trials(cfg.grid))
    if out_dir.exists():
        shutil.rmtree(out_dir)
    start = time.perf_counter()
    result = evaluate_policy(checkpoint, out_dir, cfg, world, RunInfo("proposed", "lstm", 0))
    elapsed = time.perf_counter() - start
    stat = summarize([elapsed])
    stat.update({
        "episodes": trials,
        "per_episode_s": round(elapsed / trials, 6),
        "successes": int(result.metrics["overall"]["successes"]),
        "workers": cfg.vector.workers,
        "batch_size": cfg.vector.batch_size,
        "record_images": cfg.media.record_images,
    })
    return stat


# --------------------------------------------------------------------------- dvc repro


def _dvc() -> str:
    candidate = Path(sys.executable).with_name("dvc")
    return str(candidate) if candidate.exists() else "dvc"


def up_to_date(repo: Path, timeout_s: float = 120.0) -> tuple[bool, str]:
    """Whether ``repo`` has a ``dvc.lock`` and ``dvc status`` reports nothing changed."""
    if not (repo / "dvc.lock").is_file():
        return False, f"{repo}: no dvc.lock (the pipeline never ran there)"
    try:
        proc = subprocess.run([_dvc(), "status", "--quiet"], cwd=repo, capture_output=True, text=True, timeout=timeout_s)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return False, f"{repo}: dvc status failed ({type(exc).__name__})"
    if proc.returncode != 0:
        return False, f"{repo}: dvc status reports changed stages or outputs"
    return True, f"{repo}: up to date"


def bench_repro(candidates: Sequence[Path], repeats: int, build_smoke: Path | None = None,
                timeout_s: float = 120.0) -> dict[str, Any]:
    """``repro_noop_s`` in the first up-to-date candidate; else in a new smoke repo when asked.

    A candidate is only used when ``dvc status`` is clean, so ``dvc repro`` there runs no
    stage. ``build_smoke`` (a folder) runs ``python -m movgrasp.smoke`` there first; its
    first, full repro is reported as ``first_repro_s``.
    """
    reasons = []
    for repo in candidates:
        ok, why = up_to_date(repo, timeout_s)
        reasons.append(why)
        if ok:
            return _time_repro(repo, repeats, timeout_s)
    if build_smoke is not None:
        from movgrasp.smoke import make_scratch_repo, repro

        source = Path(__file__).resolve().parents[1]
        repo = make_scratch_repo(source, build_smoke, ["experiment=ci"])
        first, _ = repro(repo)
        stat = _time_repro(repo, repeats, timeout_s)
        stat["first_repro_s"] = round(first, 3)
        return stat
    return {"skipped": "; ".join(reasons) + " (run `make smoke` or `make repro` first, or pass --build-smoke)"}


def _time_repro(repo: Path, repeats: int, timeout_s: float) -> dict[str, Any]:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        proc = subprocess.run([_dvc(), "repro"], cwd=repo, capture_output=True, text=True, timeout=timeout_s)
        times.append(time.perf_counter() - start)
        if proc.returncode != 0:
            return {"skipped": f"{repo}: dvc repro failed: {(proc.stderr or proc.stdout).strip().splitlines()[-1:]}"}
    stat = summarize(times)
    stat["repo"] = str(repo)
    return stat


__all__ = [
    "bench_augment", "bench_eval_grid", "bench_lockstep", "bench_repro", "bench_train_epoch", "bench_train_total",
    "source_logs", "up_to_date",
]
