"""Calibration files, the calibrate procedure and command, and conf/robot/*.yaml."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from conftest import FOLLOWER_IDS, RAD, make_calibration, torque_is_off, wait_until
from movgrasp.errors import DataFormatError, HardwareError
from movgrasp.robot.dynamixel import calibrate
from movgrasp.robot.dynamixel.bus import BusConfig, DynamixelBus
from movgrasp.robot.dynamixel.calibration import CalibrateConfig, calibrate_arm, load_calibration, save_calibration
from movgrasp.robot.dynamixel.follower import FollowerConfig
from movgrasp.robot.hardware import hardware_config_from_dict
from movgrasp.robot.hardware_env import HardwareEnvConfig
from xm430_emulator import INST_SYNC_READ

CONF = Path(__file__).resolve().parents[2] / "conf" / "robot"


def test_ticks_and_units_round_trip(tmp_path):
    cal = make_calibration(FOLLOWER_IDS)
    path = save_calibration(tmp_path / "c.json", cal)
    loaded = load_calibration(path, expected_ids=FOLLOWER_IDS)
    values = np.array([0.5, -1.0, 1.2, -0.3, 0.01])
    ticks = loaded.to_ticks(values)
    assert ticks[2] == round(2048 - 1.2 / RAD)                      # direction -1
    np.testing.assert_allclose(loaded.to_units(ticks), values, atol=RAD)


def test_bad_files_are_named(tmp_path):
    with pytest.raises(HardwareError, match=r"calibration file .*missing.json not found: run `python -m"):
        load_calibration(tmp_path / "missing.json")
    good = make_calibration(FOLLOWER_IDS).to_json()
    path = tmp_path / "c.json"
    path.write_text(json.dumps(good))
    with pytest.raises(HardwareError, match=r"is for servo IDs \[11, 12, 13, 14, 15\] but follower.ids is \[1, 2"):
        load_calibration(path, expected_ids=(1, 2, 3, 4, 5))
    del good["joints"][1]["zero_ticks"]
    path.write_text(json.dumps(good))
    with pytest.raises(DataFormatError, match=r"c.json: key 'joints\[1\]' is incomplete"):
        load_calibration(path)
    bad = make_calibration(FOLLOWER_IDS)
    bad.joints[4].min = -0.2
    path.write_text(json.dumps(bad.to_json()))
    with pytest.raises(HardwareError, match=r"joint gripper \(ID 15\) limit min=-0.2 m maps to tick -5225, outside"):
        load_calibration(path)


def scripted_operator(emu):
    """Answers the three prompts, moving the emulated arm as a person would."""

    def answer(prompt):
        if "zero pose" in prompt:
            for i, t in zip(FOLLOWER_IDS, (2000, 2100, 2048, 1990, 1500)):
                emu.set_present(i, t)
        elif "Open the gripper" in prompt:
            emu.set_present(15, 2500)
        else:  # the sweep: each joint to both ends while the sampler runs
            for sign in (1, -1):
                for i in FOLLOWER_IDS[:4]:
                    emu.set_present(i, 2048 + sign * 700)
                # Hold the pose until the sampler has read it, however slowly it runs: both sync
                # reads that arrive after the move see it, and the sampler sends the second only
                # once it has the first one's answer.
                seen = emu.count(INST_SYNC_READ)
                assert wait_until(lambda: emu.count(INST_SYNC_READ) >= seen + 2)
        return ""

    return answer


def test_calibrate_procedure_on_the_emulated_arm(emulated_bus):
    emu = emulated_bus()
    bus = DynamixelBus(BusConfig(port=emu.path))
    bus.connect()
    cal = calibrate_arm(bus, CalibrateConfig(sample_period_s=0.005), input_fn=scripted_operator(emu),
                        print_fn=lambda s: None)
    bus.close()
    j1, gripper = cal.joints[0], cal.joints[4]
    assert j1.zero_ticks == 2000 and j1.units_per_tick == pytest.approx(RAD)
    assert j1.max == pytest.approx((2748 - 2000) * RAD - 0.05) and j1.min == pytest.approx((1348 - 2000) * RAD + 0.05)
    assert gripper.direction == 1 and gripper.to_units(1500) == pytest.approx(-0.010)
    assert gripper.to_units(2500) == pytest.approx(0.0175)
    assert emu.write_packets() >= 1 and torque_is_off(emu)


def test_calibrate_command_writes_the_file(emulated_bus, tmp_path, capsys):
    emu = emulated_bus()
    out = tmp_path / "follower.json"
    rc = calibrate.main(["--config", str(CONF / "hardware.yaml"), "--port", emu.path, "--out", str(out)],
                        input_fn=scripted_operator(emu), print_fn=lambda s: None)
    assert rc == 0
    assert load_calibration(out, expected_ids=FOLLOWER_IDS).joints[0].zero_ticks == 2000
    assert wait_until(lambda: torque_is_off(emu))


def test_calibrate_command_reports_a_missing_port(tmp_path, capsys):
    rc = calibrate.main(["--config", str(CONF / "hardware.yaml"), "--port", "/dev/ttyUSB_missing"],
                        input_fn=lambda p: "")
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert err.startswith("movgrasp calibrate: error: robot.follower bus /dev/ttyUSB_missing: serial port")


def test_calibrate_command_reports_a_short_sweep(emulated_bus, tmp_path, capsys):
    emu = emulated_bus()
    rc = calibrate.main(["--config", str(CONF / "hardware.yaml"), "--port", emu.path, "--out", str(tmp_path / "x.json")],
                        input_fn=lambda p: (emu.set_present(15, 2600) if "Open" in p else None) or "")
    assert rc == 2 and "joint1 (ID 11) moved only 0.000 rad during the sweep" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_hardware_yaml_mirrors_the_dataclasses():
    raw = calibrate.load_robot_yaml(CONF / "hardware.yaml")
    config = hardware_config_from_dict(raw)
    follower = config.follower
    defaults = FollowerConfig()
    for f in fields(FollowerConfig):
        if f.name not in ("bus", "calibration"):
            assert getattr(follower, f.name) == getattr(defaults, f.name), f.name
    assert follower.bus.baudrate == 1_000_000 and follower.bus.ids == (11, 12, 13, 14, 15)
    assert follower.profile_ms == 100
    assert config.env == HardwareEnvConfig()
    assert config.calibrate == CalibrateConfig()
    assert config.leader.bus.ids == (1, 2, 3, 4, 5)
    assert config.camera.height == 64 and config.camera.width == 128
    sim = calibrate.load_robot_yaml(CONF / "sim.yaml")
    assert sim["backend"] == "sim" and set(sim) <= set(raw)


def test_home_pose_is_the_twins_keyframe():
    xml = (Path(__file__).resolve().parents[2] / "src/movgrasp/world/assets/open_manipulator_x.xml").read_text()
    ctrl = xml.split('<key name="home"')[1].split('ctrl="')[1].split('"')[0]
    np.testing.assert_allclose([float(v) for v in ctrl.split()], HardwareEnvConfig().home)
    assert "range=\"-0.010 0.0175\"" in xml
    cfg = CalibrateConfig()
    assert (cfg.gripper_closed_m, cfg.gripper_open_m) == (-0.010, 0.0175)


def test_unknown_key_is_named():
    from movgrasp.errors import ConfigError

    with pytest.raises(ConfigError, match=r"robot\.camera: unknown keys \['fps'\]"):
        hardware_config_from_dict({"camera": {"fps": 30}})
