"""A trial's record depends on the policy, its seed and the twin's config only, never on its batch.

The same 20 trials, evaluated with a real (tiny, quickly trained) policy at
``eval.batch_size`` 1, 7 and 20 and ``eval.workers`` 0 and 2, give byte-identical
``trials.csv`` and ``metrics.json``; and each trial's whole log (joints, raw and sent
commands, the env's info at every step) is the same bits in every batch layout, not
just the same outcome.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import numpy as np
import pytest
import yaml

from movgrasp.rollout.backends import make_sim_env, sim_reset_options
from movgrasp.rollout.eval_config import EventConfig, RunInfo, eval_config_from_mapping
from movgrasp.rollout.evaluation import evaluate_policy
from movgrasp.rollout.policy_sources import load_policy
from movgrasp.rollout.grid import build_trials
from movgrasp.rollout.loop import LoopConfig, TrialLog
from movgrasp.rollout.vector import TrialJob, VectorConfig, make_batches, run_batches

pytestmark = pytest.mark.slow  # trains the tiny policy once per session (~15 s), then 7 runs of 20 short trials

CONF = Path(__file__).resolve().parents[2] / "conf" / "eval" / "default.yaml"
RUN = RunInfo("proposed", "lstm", 0)  # the tiny checkpoint's name and method
STEPS = 40  # short episodes: at 100 rpm the object reaches the arm after about 1.5 s


def _eval_conf(batch_size: int, workers: int) -> dict:
    raw = yaml.safe_load(CONF.read_text())
    raw.pop("checkpoint")  # a stage-level key
    raw.update(workers=workers, batch_size=batch_size, record_images=False, run_tasks=["table1"])
    raw["tasks"]["table1"].update(conditions=["fixed-100", "step-100-50"], lanes=["A", "B", "C", "D", "E"],
                                  trials=2, episode_steps=STEPS)
    return raw


def test_trials_csv_is_the_same_at_every_batch_size_and_worker_count(tiny_checkpoint, world, tmp_path):
    outputs = {}
    # Every batch size and worker count; batch 1 over 2 workers spreads the trials over
    # two processes whose envs run them in another order.
    for batch_size, workers in ((1, 0), (1, 2), (7, 2), (20, 0)):
        out = tmp_path / f"b{batch_size}-w{workers}"
        result = evaluate_policy(tiny_checkpoint, out, eval_config_from_mapping(_eval_conf(batch_size, workers)),
                                 world, RUN)
        assert len(result.rows) == 20 and result.batches_run == -(-20 // batch_size)
        outputs[batch_size, workers] = ((out / "trials.csv").read_bytes(), (out / "metrics.json").read_bytes())
    reference = outputs[1, 0]
    for layout, files in outputs.items():
        assert files[0] == reference[0], f"trials.csv at batch_size, workers = {layout} differs from 1, 0"
        assert files[1] == reference[1], f"metrics.json at batch_size, workers = {layout} differs from 1, 0"


def log_digests(logs: list[TrialLog]) -> list[str]:
    """Per trial: a SHA-256 of every array it recorded (picklable: module level, for the workers)."""
    out = []
    for log in logs:
        digest = hashlib.sha256()
        for array in (log.joints, log.raw_commands, log.commands, *(log.info[k] for k in sorted(log.info))):
            digest.update(np.ascontiguousarray(array).tobytes())
        digest.update(f"{log.steps} {log.success} {log.nan_action}".encode())
        out.append(digest.hexdigest())
    return out


def test_every_logged_bit_is_the_same_in_every_batch_layout(tiny_checkpoint, world):
    trials = build_trials(eval_config_from_mapping(_eval_conf(1, 0)).grid)
    # (This module is imported by the spawned workers, which unpickle log_digests: it imports
    # nothing from a conftest, whose name the workers' sys.path may resolve to another one.)
    jobs = [TrialJob(t.trial_seed, sim_reset_options(t, world, EventConfig()), t.episode_steps, {"task": t.task})
            for t in trials]
    policy_factory = functools.partial(load_policy, str(tiny_checkpoint))
    env_factory = functools.partial(make_sim_env, world)

    def digests(batch_size: int, workers: int) -> list[str]:
        batches = make_batches(jobs, batch_size)
        todo = {key: [jobs[i] for i in batch] for key, batch in enumerate(batches)}
        done = dict(run_batches(todo, policy_factory, env_factory, log_digests, LoopConfig(),
                                VectorConfig(workers=workers, batch_size=batch_size)))
        return [d for key in range(len(batches)) for d in done[key]]

    reference = digests(1, 0)
    assert len(set(reference)) == len(jobs)  # every trial is a different trial
    for batch_size, workers in ((7, 0), (20, 2)):
        got = digests(batch_size, workers)
        changed = [trials[i].key for i, (a, b) in enumerate(zip(reference, got)) if a != b]
        assert not changed, f"batch_size {batch_size}, workers {workers}: these trials' logs differ from batch 1: {changed}"
