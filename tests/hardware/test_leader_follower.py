"""Leader-follower recording: an emulated leader mirrored onto an emulated follower.

The loop's clock is a :class:`conftest.FakeClock` wherever a test checks what the loop
does (mirroring, clipping, overruns, the watchdog), so the outcome does not depend on how
busy the machine is; :func:`test_real_clock_ticks_are_deadlines_and_overruns_are_reported`
runs it on the real clock.
"""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest

from conftest import FOLLOWER_IDS, LEADER_IDS, RAD, FakeClock, ScriptedKeys, torque_is_off, wait_until
from movgrasp.data.episode import read_episode
from movgrasp.robot.camera import Camera, CameraConfig
from movgrasp.robot.dynamixel.bus import BusConfig
from movgrasp.robot.dynamixel.follower import DynamixelFollower, FollowerConfig
from movgrasp.robot.dynamixel.leader import DynamixelLeader, LeaderConfig
from movgrasp.robot.hardware import RecordConfig
from movgrasp.teleop.leader_follower import record_episodes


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
    clock = FakeClock()
    files = record_episodes(leader, follower, config, keys=keys, clock=clock, sleep=clock.sleep,
                            print_fn=lambda s: None)
    assert [f.name for f in files] == ["hardware_000_laneA.npz"]       # "q" before the second episode
    ep = read_episode(files[0])
    assert ep.length == 8 and ep.images.shape == (8, 64, 128, 3)
    assert ep.meta["source"] == "hardware" and ep.meta["lane"] == "A" and ep.meta["fps"] == pytest.approx(50.0)
    # No step took time: every tick one period after the last, none overran, none held.
    np.testing.assert_allclose(ep.timestamps, 0.02 * np.arange(8), atol=1e-9)
    assert ep.meta["overruns"] == 0 and ep.meta["held_steps"] == 0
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
    clock = FakeClock()
    files = record_episodes(leader, follower, config, keys=ScriptedKeys([""], on_poll=jump), clock=clock,
                            sleep=clock.sleep, print_fn=lambda s: None)
    ep = read_episode(files[0])
    step = np.abs(np.diff(ep.commands[:, 2]))
    assert step.max() <= 0.25 + 1e-5
    assert ep.commands[:, 2].max() == pytest.approx(1.4, abs=1e-5)   # clipped to the calibrated limit


def test_stop_key_and_overrun_watchdog(emulated_bus, calibration_files, video_file, tmp_path):
    leader_emu, follower_emu, leader, follower = make_pair(emulated_bus, calibration_files, video_file)
    clock = FakeClock()
    keys = ScriptedKeys([""])

    def slow_then_stop(n):
        if n == 2:
            leader_emu.set_present(1, 2048 + 100)
            clock.t += 0.06                          # step 1 overruns its 20 ms period by 40 ms
        return "s" if n == 4 else None

    read_leader = leader.read

    def late_leader():                               # step 2's leader read ends 18 ms into the step:
        if keys.polls == 2:                          # past the 15 ms watchdog, inside the period
            clock.t += 0.018
        return read_leader()

    keys.on_poll = slow_then_stop
    leader.read = late_leader
    config = RecordConfig(out_dir=str(tmp_path), episode_steps=50, period_s=0.02, watchdog_s=0.015, lanes=("A",))
    files = record_episodes(leader, follower, config, keys=keys, clock=clock, sleep=clock.sleep,
                            print_fn=lambda s: None)
    ep = read_episode(files[0])
    assert ep.length == 4 and ep.meta["stopped_by"] == "key"
    assert ep.meta["overruns"] == 1 and ep.meta["held_steps"] == 1
    # The overrun tick comes when the step ended (no catch-up); the held step keeps its period.
    np.testing.assert_allclose(ep.timestamps, [0.0, 0.02, 0.08, 0.10], atol=1e-9)
    # Step 2 held the follower where it was instead of sending the leader's +100 ticks; step 3 sent them.
    assert ep.commands[2, 0] == pytest.approx(ep.joints[2, 0], abs=1e-4)
    assert ep.commands[2, 0] == pytest.approx(0.0, abs=1e-4)
    assert ep.commands[3, 0] == pytest.approx(100 * RAD, abs=1e-4)


def test_real_clock_ticks_are_deadlines_and_overruns_are_reported(emulated_bus, calibration_files, video_file,
                                                                  tmp_path):
    """The loop on ``time.monotonic``/``time.sleep``, with one step made slow on purpose.

    Only what holds however busy the machine is: ticks are deadlines, one period apart
    unless the step overran; every late tick is counted; the loop really waited.
    """
    leader_emu, follower_emu, leader, follower = make_pair(emulated_bus, calibration_files, video_file)

    def slow(n):
        if n == 3:
            time.sleep(0.06)                         # this step overruns its 20 ms period
        return None

    config = RecordConfig(out_dir=str(tmp_path), episode_steps=10, period_s=0.02, watchdog_s=0.5, lanes=("A",))
    started = time.monotonic()
    files = record_episodes(leader, follower, config, keys=ScriptedKeys([""], on_poll=slow), print_fn=lambda s: None)
    wall = time.monotonic() - started
    ep = read_episode(files[0])
    gaps = np.diff(ep.timestamps)
    assert ep.length == 10 and (gaps >= 0.02 - 1e-9).all()
    late = gaps > 0.02 + 1e-9
    assert late[2] and ep.meta["overruns"] == late.sum() >= 1   # the slow step, and any the machine caused
    assert wall >= ep.timestamps[-1] >= 9 * 0.02 + 0.04 - 1e-6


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
