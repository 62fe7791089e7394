"""Leader-follower recording: an emulated leader mirrored onto an emulated follower."""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest

from conftest import FOLLOWER_IDS, LEADER_IDS, RAD, ScriptedKeys, torque_is_off, wait_until
from movgrasp.data.episode import read_episode
from movgrasp.robot.camera import Camera, CameraConfig
from movgrasp.robot.dynamixel.bus import BusConfig
from movgrasp.robot.dynamixel.follower import DynamixelFollower, FollowerConfig
from movgrasp.teleop.leader_follower import DynamixelLeader, LeaderConfig, RecordConfig, record_episodes


def make_pair(emulated_bus, calibration_files, video_file, period=0.02):
    leader_emu = emulated_bus(LEADER_IDS)
    follower_emu = emulated_bus(FOLLOWER_IDS)
    leader = DynamixelLeader(LeaderConfig(bus=BusConfig(port=leader_emu.path, ids=LEADER_IDS, name="leader"),
                                          calibration=str(calibration_files[1])))
    follower = DynamixelFollower(
        FollowerConfig(bus=BusConfig(port=follower_emu.path, ids=FOLLOWER_IDS), calibration=str(calibration_files[0]),
                       period_s=period, profile_acceleration_ms=0),
        camera=Camera(CameraConfig(source=str(video_file), loop_file=True)),
    )
    return leader_emu, follower_emu, leader, follower


def test_leader_is_mirrored_and_logged(emulated_bus, calibration_files, video_file, tmp_path):
    leader_emu, follower_emu, leader, follower = make_pair(emulated_bus, calibration_files, video_file)
    leader_emu.set_present(1, 2048 + 200)          # joint1 at +0.307 rad before the episode

    def move_leader(n):                             # the operator's hand, one tick per step
        leader_emu.set_present(2, 2048 - 20 * n)
        return None

    keys = ScriptedKeys(["", "q"], on_poll=move_leader)
    config = RecordConfig(out_dir=str(tmp_path / "raw"), episode_steps=8, period_s=0.02, watchdog_s=0.5,
                          lanes=("A", "C"))
    files = record_episodes(leader, follower, config, keys=keys, print_fn=lambda s: None)
    assert [f.name for f in files] == ["hardware_000_laneA.npz"]       # "q" before the second episode
    ep = read_episode(files[0])
    assert ep.length == 8 and ep.images.shape == (8, 64, 128, 3)
    assert ep.meta["source"] == "hardware" and ep.meta["lane"] == "A" and ep.meta["fps"] == pytest.approx(50.0)
    # Ticks are deadlines: exactly one period apart unless a step overran (then later, never earlier).
    gaps = np.diff(ep.timestamps)
    assert (gaps >= 0.02 - 1e-9).all()
    if ep.meta["overruns"] == 0:
        np.testing.assert_allclose(gaps, 0.02, atol=1e-9)
    # The follower was brought to the leader's pose before recording: joint1 mirrored from step 0.
    np.testing.assert_allclose(ep.joints[:, 0], 200 * RAD, atol=1e-4)
    # commands[t] is the leader's joint2 read at step t; joints[t+1] is the follower after it.
    np.testing.assert_allclose(ep.commands[:, 1], -20 * RAD * np.arange(8), atol=1e-4)
    np.testing.assert_allclose(ep.joints[1:, 1], ep.commands[:-1, 1], atol=1e-4)
    assert wait_until(lambda: torque_is_off(follower_emu))
    assert leader_emu.write_packets() == 5 and torque_is_off(leader_emu)  # leader: torque-off writes only


def test_fast_leader_motion_is_rate_clipped(emulated_bus, calibration_files, video_file, tmp_path):
    leader_emu, follower_emu, leader, follower = make_pair(emulated_bus, calibration_files, video_file)

    def jump(n):
        if n == 2:
            leader_emu.set_present(3, 2048 - 1500)   # joint3 (direction -1) jumps to +2.3 rad, past its 1.4 limit
        return None

    config = RecordConfig(out_dir=str(tmp_path), episode_steps=10, period_s=0.02, watchdog_s=0.5, lanes=("B",))
    files = record_episodes(leader, follower, config, keys=ScriptedKeys([""], on_poll=jump), print_fn=lambda s: None)
    ep = read_episode(files[0])
    step = np.abs(np.diff(ep.commands[:, 2]))
    assert step.max() <= 0.25 + 1e-5
    assert ep.commands[:, 2].max() == pytest.approx(1.4, abs=1e-5)   # clipped to the calibrated limit


def test_stop_key_and_overrun_watchdog(emulated_bus, calibration_files, video_file, tmp_path):
    leader_emu, follower_emu, leader, follower = make_pair(emulated_bus, calibration_files, video_file)

    def slow_then_stop(n):
        if n == 2:
            leader_emu.set_present(1, 2048 + 100)
            time.sleep(0.06)                         # this step overruns its 20 ms period
        return "s" if n == 4 else None

    config = RecordConfig(out_dir=str(tmp_path), episode_steps=50, period_s=0.02, watchdog_s=0.015, lanes=("A",))
    files = record_episodes(leader, follower, config, keys=ScriptedKeys([""], on_poll=slow_then_stop),
                            print_fn=lambda s: None)
    ep = read_episode(files[0])
    assert ep.length == 4 and ep.meta["stopped_by"] == "key"
    assert ep.meta["overruns"] >= 1


@pytest.mark.parametrize("sig, raised", [(signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, SystemExit)],
                         ids=["SIGINT", "SIGTERM"])
def test_signal_during_recording_turns_torque_off(emulated_bus, calibration_files, video_file, tmp_path, ctrl_c,
                                                  sig, raised):
    leader_emu, follower_emu, leader, follower = make_pair(emulated_bus, calibration_files, video_file)
    timers = []
    before = signal.getsignal(signal.SIGTERM)

    def signal_soon(n):                             # armed from inside the recording loop
        if n == 1:
            timers.append(threading.Timer(0.2, lambda: os.kill(os.getpid(), sig)))
            timers[0].start()
        return None

    config = RecordConfig(out_dir=str(tmp_path), episode_steps=1000, period_s=0.02, lanes=("A",))
    with pytest.raises(raised) as exc:
        record_episodes(leader, follower, config, keys=ScriptedKeys([""], on_poll=signal_soon), print_fn=lambda s: None)
    if sig == signal.SIGTERM:
        assert exc.value.code == 128 + signal.SIGTERM
        assert signal.getsignal(signal.SIGTERM) == before   # the handler is there only while recording
    assert wait_until(lambda: torque_is_off(follower_emu))
    assert not list(tmp_path.glob("*.npz"))       # an interrupted episode is not written
