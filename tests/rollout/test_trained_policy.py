"""The loop with a real, quickly trained policy (tiny lstm from the models package)."""

import numpy as np
import pytest
from conftest import make_trial, options

from movgrasp.models import Policy
from movgrasp.rollout.backends import make_sim_env
from movgrasp.rollout.summaries import summarise_logs
from movgrasp.rollout.labels import LabelConfig
from movgrasp.rollout.loop import LoopConfig, command_limits, run_trial
from movgrasp.rollout.vector import TrialJob, run_lockstep

pytestmark = pytest.mark.slow  # trains a policy once per session (~15 s)


def test_trained_policy_trial_is_deterministic_and_clipped(tiny_checkpoint, env, world):
    policy = Policy.from_checkpoint(tiny_checkpoint)
    cfg = LoopConfig(max_step_change=(0.05, 0.05, 0.05, 0.05, 0.002))
    trial = make_trial("fixed-75", "D", seed=100042)
    first = run_trial(env, policy, trial.trial_seed, options(trial, world), 60, cfg)
    again = run_trial(env, Policy.from_checkpoint(tiny_checkpoint), trial.trial_seed, options(trial, world), 60, cfg)
    np.testing.assert_array_equal(first.raw_commands, again.raw_commands)
    np.testing.assert_array_equal(first.commands, again.commands)
    np.testing.assert_array_equal(first.joints, again.joints)
    low, high = command_limits(env)
    assert np.all(first.commands >= low - 1e-6) and np.all(first.commands <= high + 1e-6)
    change = np.abs(np.diff(np.concatenate([first.joints[:1], first.commands]), axis=0))
    assert np.all(change <= np.asarray(cfg.max_step_change) + 1e-6)


def test_trained_policy_lockstep_rows_equal_one_at_a_time(tiny_checkpoint, env, world, arm):
    trials = [make_trial("fixed-100", lane, seed=100050 + i) for i, lane in enumerate("ACD")]
    jobs = [TrialJob(t.trial_seed, options(t, world), 80, {"task": t.task}) for t in trials]
    envs = [make_sim_env(world, 140) for _ in trials]
    try:
        batched = run_lockstep(envs, Policy.from_checkpoint(tiny_checkpoint), jobs)
    finally:
        for e in envs:
            e.close()
    policy = Policy.from_checkpoint(tiny_checkpoint)
    alone = [run_trial(env, policy, j.seed, j.options, j.steps, meta=j.meta) for j in jobs]
    rows_b = summarise_logs(batched, LabelConfig(), arm, keep_media=False)
    rows_a = summarise_logs(alone, LabelConfig(), arm, keep_media=False)
    key = ("success", "failure", "grasp_time", "episode_time")
    assert [[r[k] for k in key] for r in rows_b] == [[r[k] for k in key] for r in rows_a]
    for b, a in zip(batched, alone):
        # Policy.step is batch-invariant: bit for bit, not just to float32 rounding
        np.testing.assert_array_equal(b.raw_commands, a.raw_commands)
        np.testing.assert_array_equal(b.commands, a.commands)
