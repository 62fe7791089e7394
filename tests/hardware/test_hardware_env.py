"""The hardware env: the twin's reset/step API over the emulated follower and a video camera."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import FOLLOWER_IDS, FakeClock, torque_is_off, wait_until
from movgrasp.robot.camera import Camera, CameraConfig
from movgrasp.robot.dynamixel.bus import BusConfig
from movgrasp.robot.dynamixel.follower import DynamixelFollower, FollowerConfig
from movgrasp.robot.hardware_env import CallbackOperator, HardwareEnvConfig, HardwareGraspEnv
from movgrasp.robot.realtime import LoopTimer


def make_env(emu, calibration, video, judge, watchdog_s=0.5, max_steps=6, clock=None):
    """The env on a :class:`conftest.FakeClock` (``clock``, or a new one): its watchdog and
    deadlines follow the test's logic, not the machine's load."""
    clock = clock if clock is not None else FakeClock()
    robot = DynamixelFollower(
        FollowerConfig(bus=BusConfig(port=emu.path, ids=FOLLOWER_IDS), calibration=str(calibration), period_s=0.02,
                       profile_acceleration_ms=0),
        camera=Camera(CameraConfig(source=str(video), loop_file=True)),
    )
    trials = []
    operator = CallbackOperator(judge=judge, prepare=trials.append)
    env = HardwareGraspEnv(robot, HardwareEnvConfig(period_s=0.02, max_steps=max_steps, watchdog_s=watchdog_s,
                                                    home_timeout_s=2.0), operator, clock=clock, sleep=clock.sleep)
    return env, trials


def test_episode_with_operator_success(emulated_bus, calibration_files, video_file):
    emu = emulated_bus()
    env, trials = make_env(emu, calibration_files[0], video_file, judge=lambda trial: (False, "late"))
    obs, info = env.reset(seed=100000, options={"lane": "B", "object": "red_cylinder"})
    assert trials[0]["lane"] == "B" and trials[0]["seed"] == 100000
    assert obs["image"].shape == (64, 128, 3) and obs["image"].dtype == np.uint8
    np.testing.assert_allclose(obs["joints"], env.config.home, atol=env.config.home_tolerance)
    assert env.observation_space.contains(obs)
    truncated = False
    steps = 0
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(np.asarray(env.config.home, np.float32))
        steps += 1
        assert not terminated
    assert steps == 6 and info["is_success"] is False and info["failure"] == "late"
    assert info["backend"] == "hardware" and not info["held"]
    from movgrasp.rollout.loop import INFO_KEYS

    assert set(INFO_KEYS) <= set(info)          # the closed-loop evaluator's info contract
    assert info["gripper_opening"] == pytest.approx(0.040 + 2 * obs["joints"][4])
    env.close()
    assert wait_until(lambda: torque_is_off(emu))


def test_watchdog_holds_position_when_a_step_overruns(emulated_bus, calibration_files, video_file):
    emu = emulated_bus()
    clock = FakeClock()
    env, _ = make_env(emu, calibration_files[0], video_file, judge=lambda trial: True, watchdog_s=0.02, clock=clock)
    obs, _ = env.reset(seed=0)
    target = obs["joints"] + np.array([0.2, 0, 0, 0, 0], np.float32)
    clock.t += 0.03                                   # the policy took longer than a period
    obs, _, _, _, info = env.step(target)
    assert info["held"] and info["held_steps"] == 1
    np.testing.assert_allclose(info["command_sent"], obs["joints"], atol=1e-3)   # stayed where it was
    obs, _, _, _, info = env.step(target)             # on time: sent
    assert not info["held"]
    assert info["command_sent"][0] == pytest.approx(target[0], abs=1e-5)
    _, _, _, _, info = env.step(np.full(5, np.nan, np.float32))
    assert info["held"] and info["failure"] == "nan_action"
    env.close()


def test_loop_timer_reports_overruns(caplog):
    clock = {"t": 0.0}
    timer = LoopTimer(0.1, clock=lambda: clock["t"], sleep=lambda s: clock.__setitem__("t", clock["t"] + s))
    timer.start()
    assert timer.wait() == pytest.approx(0.1)
    clock["t"] += 0.25                               # a step of 250 ms
    with caplog.at_level("WARNING", logger="movgrasp.hardware"):
        tick = timer.wait()
    assert timer.overruns == 1 and timer.worst_s == pytest.approx(0.15)
    assert tick == pytest.approx(0.35) and "overran its 100 ms period by 150.0 ms" in caplog.text


class HomePolicy:
    """A stand-in for ``movgrasp.models.Policy``: always commands the home pose + a j1 offset."""

    def __init__(self, home):
        self.home = np.asarray(home, np.float32) + np.array([0.1, 0, 0, 0, 0], np.float32)

    def reset(self, batch_size=1):
        pass

    def step(self, image, joints):
        assert image.shape == (64, 128, 3)
        return self.home


def test_the_closed_loop_evaluator_runs_unchanged(emulated_bus, calibration_files, video_file):
    from movgrasp.rollout.loop import run_trial

    emu = emulated_bus()
    env, _ = make_env(emu, calibration_files[0], video_file, judge=lambda trial: True, max_steps=5)
    log = run_trial(env, HomePolicy(env.config.home), seed=100000, options={"lane": "D"}, steps=5)
    env.close()
    assert log.success and log.commands.shape == (5, 5)
    assert log.joints[-1][0] == pytest.approx(env.config.home[0] + 0.1, abs=1e-3)
