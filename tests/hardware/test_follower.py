"""The follower ``Robot`` over the emulated bus: set-up, clipping, safety, errors."""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest

from conftest import FOLLOWER_IDS, make_calibration, settled, torque_is_off, wait_until
from movgrasp.errors import HardwareError
from movgrasp.robot.base import Robot
from movgrasp.robot.camera import Camera, CameraConfig
from movgrasp.robot.dynamixel.bus import BusConfig
from movgrasp.robot.dynamixel.follower import DynamixelFollower, FollowerConfig
from movgrasp.robot.dynamixel.tables import DriveMode


def make_follower(emu, calibration, video=None, **kwargs) -> DynamixelFollower:
    config = FollowerConfig(bus=BusConfig(port=emu.path, ids=FOLLOWER_IDS), calibration=str(calibration), **kwargs)
    camera = Camera(CameraConfig(source=str(video), loop_file=True)) if video else None
    return DynamixelFollower(config, camera=camera)


def test_features_known_while_disconnected(calibration_files):
    robot = DynamixelFollower(FollowerConfig(bus=BusConfig(port="/dev/nonexistent"), calibration=str(calibration_files[0])))
    assert isinstance(robot, Robot) and not robot.is_connected
    assert robot.joint_names == ("joint1", "joint2", "joint3", "joint4", "gripper")
    np.testing.assert_allclose(robot.joint_high, [3.0, 1.5, 1.4, 1.97, 0.0175], rtol=1e-6)
    assert robot.action_features["command"]["shape"] == (5,)
    with pytest.raises(HardwareError, match="not connected"):
        robot.send(np.zeros(5))


def test_connect_configures_servos_then_enables_torque(emulated_bus, calibration_files):
    emu = emulated_bus()
    with make_follower(emu, calibration_files[0]) as robot:
        assert robot.is_connected
        for i in FOLLOWER_IDS:
            assert emu.get(i, "torque_enable") == 1
            assert emu.get(i, "drive_mode") & DriveMode.TIME_BASED_PROFILE
            assert emu.get(i, "profile_velocity") == 100       # one 0.1 s period
            assert emu.get(i, "profile_acceleration") == 20
            assert emu.get(i, "goal_position") == 2048         # no jump when torque comes on
        assert [emu.get(i, "operating_mode") for i in FOLLOWER_IDS] == [3, 3, 3, 3, 5]
        assert emu.get(12, "min_position_limit") < 2048 < emu.get(12, "max_position_limit")
        # Torque is the last thing switched on.
        last_torque = max(t for t, _, v in emu.writes("torque_enable") if v == 1)
        assert all(t <= last_torque for t, _, _ in emu.writes("profile_velocity"))
    assert wait_until(lambda: torque_is_off(emu))


def test_limits_and_rate_clipping_hold(emulated_bus, calibration_files):
    emu = emulated_bus()
    with make_follower(emu, calibration_files[0]) as robot:
        sent = robot.send([10.0, -10.0, 0.1, 0.0, 1.0])
        np.testing.assert_allclose(sent, [0.25, -0.25, 0.1, 0.0, 0.01], atol=1e-6)
        for _ in range(30):
            sent = robot.send([10.0, -10.0, 0.1, 0.0, 1.0])
        np.testing.assert_allclose(sent, [3.0, -1.5, 0.1, 0.0, 0.0175], atol=1e-6)
        cal = robot.calibration
        assert wait_until(lambda: emu.get(11, "goal_position") == cal.to_ticks(sent)[0])
        # Every goal ever written lies inside the calibrated limits and within max_step of the previous one.
        goals = {i: [v for _, j, v in emu.writes("goal_position") if j == i] for i in FOLLOWER_IDS}
        for k, i in enumerate(FOLLOWER_IDS):
            values = np.array([cal.joints[k].to_units(v) for v in goals[i]])
            assert values.min() >= cal.joints[k].min - 1e-3 and values.max() <= cal.joints[k].max + 1e-3
            step = np.abs(np.diff(values)).max()
            assert step <= robot.config.max_step[k] + cal.joints[k].units_per_tick
        with pytest.raises(HardwareError, match="non-finite"):
            robot.send([np.nan, 0, 0, 0, 0])


def test_dry_run_reads_but_never_writes(emulated_bus, calibration_files, video_file):
    emu = emulated_bus()
    with make_follower(emu, calibration_files[0], video_file, dry_run=True) as robot:
        obs = robot.observe()
        assert obs["image"].shape == (64, 128, 3) and obs["joints"].shape == (5,)
        sent = robot.send([1.0, 0, 0, 0, 0])
        assert sent[0] == pytest.approx(0.25)
        robot.hold()
    settled(emu)                  # every packet the robot sent is handled: none was a write
    assert emu.write_packets() == 0
    assert emu.count(0x82) >= 2  # it did read


def test_torque_off_on_an_exception(emulated_bus, calibration_files):
    emu = emulated_bus()
    with pytest.raises(RuntimeError, match="policy failed"):
        with make_follower(emu, calibration_files[0]) as robot:
            robot.send([0.1, 0, 0, 0, 0])
            raise RuntimeError("policy failed")
    assert wait_until(lambda: torque_is_off(emu))
    assert emu.writes("torque_enable")[-1][2] == 0


def test_torque_off_on_sigint(emulated_bus, calibration_files, ctrl_c):
    emu = emulated_bus()
    robot = make_follower(emu, calibration_files[0])
    timer = threading.Timer(0.15, lambda: os.kill(os.getpid(), signal.SIGINT))
    with pytest.raises(KeyboardInterrupt):
        with robot:
            timer.start()  # armed once connected: Ctrl-C lands in the loop, however slow the set-up
            while True:  # a control loop at 100 Hz, interrupted by Ctrl-C
                robot.read_joints()
                robot.send([0.5, 0, 0, 0, 0])
                time.sleep(0.01)
    assert wait_until(lambda: torque_is_off(emu))
    assert not robot.is_connected


def test_corrupted_status_packet_stops_safely(emulated_bus, calibration_files):
    emu = emulated_bus()
    robot = make_follower(emu, calibration_files[0])
    robot.connect()
    robot.read_joints()
    emu.corrupt_ids = {12}
    with pytest.raises(HardwareError, match=r"corrupted status packet from servo ID 12") as err:
        robot.read_joints()
    assert "\n" not in str(err.value)
    assert wait_until(lambda: torque_is_off(emu))
    assert not robot.is_connected


def test_missing_status_packet_stops_safely(emulated_bus, calibration_files):
    emu = emulated_bus()
    with make_follower(emu, calibration_files[0]) as robot:
        emu.silent_ids = {15}
        with pytest.raises(HardwareError, match=r"servo ID 15 does not answer"):
            robot.hold()
    assert wait_until(lambda: torque_is_off(emu))


def test_wrong_model_leaves_torque_off(emulated_bus, calibration_files):
    emu = emulated_bus(model_number=[1020, 1020, 1020, 1060, 1020])
    with pytest.raises(HardwareError, match=r"servo ID 14 is a XL430-W250"):
        make_follower(emu, calibration_files[0]).connect()
    assert torque_is_off(emu)
    assert not [v for _, _, v in emu.writes("torque_enable") if v == 1]


def test_arm_outside_its_calibration_is_refused(emulated_bus, calibration_files):
    emu = emulated_bus(positions=[2048, 2048, 2048, 2048, 3500])  # gripper far past its open end
    with pytest.raises(HardwareError, match=r"joint gripper \(ID 15\) is at .* outside its calibrated range"):
        make_follower(emu, calibration_files[0]).connect()
    assert not [v for _, _, v in emu.writes("torque_enable") if v == 1]


def test_out_of_range_calibration_is_refused_before_the_port_opens(tmp_path):
    calibration = make_calibration(FOLLOWER_IDS)
    calibration.joints[0].max = 3.3  # 2048 + 3.3 / (2 pi / 4096) = 4199 > 4095
    path = tmp_path / "bad.json"
    path.write_text(__import__("json").dumps(calibration.to_json()))
    robot = DynamixelFollower(FollowerConfig(bus=BusConfig(port="/dev/ttyUSB_missing"), calibration=str(path)))
    with pytest.raises(HardwareError, match=r"joint joint1 \(ID 11\) limit max=3.3 rad maps to tick 4199, outside"):
        robot.connect()


def test_camera_without_frames_stops_safely(emulated_bus, calibration_files, video_file):
    emu = emulated_bus()
    config = FollowerConfig(bus=BusConfig(port=emu.path), calibration=str(calibration_files[0]))
    robot = DynamixelFollower(config, camera=Camera(CameraConfig(source=str(video_file), timeout_s=0.2)))
    robot.connect()
    with pytest.raises(HardwareError, match=r"gave no frame"):
        for _ in range(13):
            robot.observe()
    assert wait_until(lambda: torque_is_off(emu))
