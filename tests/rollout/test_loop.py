"""The control loop on the real twin: determinism, clipping, NaN handling."""

import numpy as np
import pytest
from conftest import make_trial, options
from scripted import Constant, HoldHome, NaNAt

from movgrasp.errors import ConfigError
from movgrasp.rollout.policy_sources import IdealPolicy
from movgrasp.rollout.loop import LoopConfig, clip_command, command_limits, run_trial


def _run(env, world, policy, trial, cfg=LoopConfig()):
    return run_trial(env, policy, trial.trial_seed, options(trial, world), trial.episode_steps, cfg)


def test_limits_are_the_envs_action_space_from_the_mjcf(env):
    low, high = command_limits(env)
    model = env.unwrapped.model
    ids = [model.actuator(n).id for n in ("joint1", "joint2", "joint3", "joint4")]
    np.testing.assert_allclose(low[:4], model.actuator_ctrlrange[ids, 0], rtol=1e-6)
    np.testing.assert_allclose(high[:4], model.actuator_ctrlrange[ids, 1], rtol=1e-6)
    np.testing.assert_array_equal(low, env.action_space.low)
    np.testing.assert_array_equal(high, env.action_space.high)


def test_trial_is_deterministic_under_its_seed_even_after_other_trials(env, world):
    trial = make_trial("step-50-100", "B", seed=100123)
    first = _run(env, world, IdealPolicy(), trial)
    _run(env, world, IdealPolicy(), make_trial("random", "E", seed=100999))  # something else in between
    again = _run(env, world, IdealPolicy(), trial)
    np.testing.assert_array_equal(first.commands, again.commands)
    np.testing.assert_array_equal(first.joints, again.joints)
    for key in first.info:
        np.testing.assert_array_equal(first.info[key], again.info[key])
    other = _run(env, world, IdealPolicy(), make_trial("step-50-100", "B", seed=100124))
    assert not np.array_equal(first.info["object_pos"], other.info["object_pos"])


def test_clipping_holds_for_wild_commands(env, world):
    cfg = LoopConfig(max_step_change=(0.2, 0.1, 0.1, 0.3, 0.005))
    low, high = command_limits(env)
    for command in ([10.0, -10.0, 10.0, -10.0, 1.0], [-10.0, 10.0, -10.0, 10.0, -1.0]):
        log = _run(env, world, Constant(command), make_trial(steps=30), cfg)
        assert log.steps == 30
        assert np.all(log.commands >= low - 1e-6) and np.all(log.commands <= high + 1e-6)
        change = np.abs(np.diff(np.concatenate([log.joints[:1], log.commands]), axis=0))
        assert np.all(change <= np.asarray(cfg.max_step_change) + 1e-6)
        assert np.any(np.abs(log.raw_commands - log.commands) > 1.0)  # it was clipped, not obeyed
        # the limits are reached after enough steps, the rate limit before
        assert np.any(np.isclose(log.commands[-1], low) | np.isclose(log.commands[-1], high))


def test_clip_command_is_rate_then_range():
    prev = np.zeros(2)
    out = clip_command(np.array([5.0, -0.05]), prev, np.array([-1.0, -1.0]), np.array([0.3, 1.0]), np.array([0.5, 0.5]))
    np.testing.assert_allclose(out, [0.3, -0.05])


def test_nan_command_stops_the_trial_unsent(env, world):
    log = _run(env, world, NaNAt(4), make_trial())
    assert log.nan_action and not log.success
    assert log.steps == 4 and log.raw_commands.shape[0] == 5
    assert np.isnan(log.raw_commands[-1]).all()


def test_holding_still_runs_the_whole_episode(env, world):
    log = _run(env, world, HoldHome(), make_trial(), LoopConfig(record_images=True))
    assert log.steps == 140 and not log.success
    assert log.images.shape == (140, 64, 128, 3) and log.images.dtype == np.uint8
    assert log.episode_time == pytest.approx(14.0)


def test_bad_max_step_change_is_refused(env, world):
    with pytest.raises(ConfigError, match="max_step_change"):
        _run(env, world, HoldHome(), make_trial(steps=2), LoopConfig(max_step_change=(0.1, 0.1)))
    with pytest.raises(ConfigError, match="positive"):
        _run(env, world, HoldHome(), make_trial(steps=2), LoopConfig(max_step_change=(0.1, 0.1, 0.0, 0.1, 0.1)))
