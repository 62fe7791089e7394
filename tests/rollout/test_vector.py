"""Lock-step batches give the same trials as one-at-a-time runs; workers change nothing."""

import functools

import numpy as np
import pytest
from conftest import make_trial, options

from movgrasp.rollout.backends import make_sim_env, sim_arm_facts
from movgrasp.rollout.policy_sources import IdealPolicy
from movgrasp.rollout.summaries import summarise_logs
from movgrasp.rollout.labels import LabelConfig
from movgrasp.rollout.loop import LoopConfig, run_trial
from movgrasp.rollout.vector import TrialJob, VectorConfig, make_batches, run_batches, run_lockstep

TRIALS = [make_trial("fixed-100", "A", seed=100001), make_trial("step-100-50", "D", seed=100002),
          make_trial("random", "E", seed=100003)]


def _jobs(world, trials=TRIALS):
    return [TrialJob(t.trial_seed, options(t, world), t.episode_steps, {"task": t.task}) for t in trials]


def test_lockstep_equals_one_at_a_time(env, world):
    envs = [make_sim_env(world, 140) for _ in TRIALS]
    try:
        batched = run_lockstep(envs, IdealPolicy(), _jobs(world))
    finally:
        for e in envs:
            e.close()
    for trial, log in zip(TRIALS, batched):
        alone = run_trial(env, IdealPolicy(), trial.trial_seed, options(trial, world), 140)
        np.testing.assert_array_equal(log.commands, alone.commands)
        np.testing.assert_array_equal(log.info["object_pos"], alone.info["object_pos"])
        assert log.success == alone.success


def test_batches_never_mix_episode_lengths():
    jobs = [TrialJob(i, {}, 140 if i < 5 else 300, {}) for i in range(9)]
    assert make_batches(jobs, 3) == [[0, 1, 2], [3, 4], [5, 6, 7], [8]]


@pytest.mark.slow
def test_worker_processes_give_the_same_summaries(world):
    env = make_sim_env(world, 140)
    arm = sim_arm_facts(env)
    env.close()
    batches = {0: _jobs(world, TRIALS[:2]), 1: _jobs(world, TRIALS[2:])}
    summarise = functools.partial(summarise_logs, labels=LabelConfig(), arm=arm, keep_media=False)
    factory = functools.partial(make_sim_env, world)
    here = dict(run_batches(batches, IdealPolicy, factory, summarise, LoopConfig(), VectorConfig(workers=0)))
    there = dict(run_batches(batches, IdealPolicy, factory, summarise, LoopConfig(), VectorConfig(workers=2)))
    assert here == there
    assert [s["success"] for s in here[0] + here[1]] == [1, 1, 1]
