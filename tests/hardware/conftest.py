"""Fixtures for the hardware backend: emulated XM430 buses on pseudo-terminals, a
calibration file matching them, and a small video file for the camera."""

from __future__ import annotations

import math
import time
from pathlib import Path

import cv2
import dynamixel_sdk.port_handler as sdk_port
import numpy as np
import pytest

from movgrasp.robot.base import JOINT_NAMES
from movgrasp.robot.dynamixel.bus import BusConfig, DynamixelBus
from movgrasp.robot.dynamixel.calibration import Calibration, JointCalibration, save_calibration
from xm430_emulator import EmulatedXM430Bus

FOLLOWER_IDS = (11, 12, 13, 14, 15)
LEADER_IDS = (1, 2, 3, 4, 5)
RAD = 2 * math.pi / 4096
GRIPPER_M_PER_TICK = 0.0275 / 1000  # closed..open stroke over 1000 ticks
#: Limits of the twin's actuators (open_manipulator_x.xml), j1 narrowed to stay in 0..4095.
LIMITS = ((-3.0, 3.0), (-1.5, 1.5), (-1.5, 1.4), (-1.7, 1.97), (-0.010, 0.0175))


def make_calibration(ids, arm="follower") -> Calibration:
    joints = []
    for k, (name, dxl_id) in enumerate(zip(JOINT_NAMES, ids)):
        upt = GRIPPER_M_PER_TICK if name == "gripper" else RAD
        joints.append(JointCalibration(name=name, id=dxl_id, zero_ticks=2048.0, direction=1 if k != 2 else -1,
                                       units_per_tick=upt, min=LIMITS[k][0], max=LIMITS[k][1],
                                       unit="m" if name == "gripper" else "rad"))
    return Calibration(joints=joints, arm=arm)


#: Longest wait for the emulator thread to catch up, in s. It only bounds a failing test: a
#: passing one goes on as soon as the condition holds, so it can be generous for a busy machine.
SETTLE_TIMEOUT_S = 30.0

#: The USB latency the SDK allows for in every status-packet timeout when the bus is emulated,
#: in ms (dynamixel_sdk: timeout = bytes x byte time + 2 x LATENCY_TIMER + 2 ms; 16 ms for a
#: real U2D2, about 34 ms in all). The emulator answers from a thread of the test process, so
#: on a loaded machine it can be scheduled later than that; 250 ms makes it about 0.5 s.
EMULATED_LATENCY_MS = 250.0


def wait_until(predicate, timeout=SETTLE_TIMEOUT_S):
    """The emulator answers from its own thread; give it a moment."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


class ScriptedKeys:
    """Keyboard stand-in: answers to ``wait`` in order; ``poll`` calls ``on_poll(n)`` each step.

    ``n`` counts polls from 1, so a scripted operator can act at a given step; what
    ``on_poll`` returns is the key pressed (``None``: none).
    """

    def __init__(self, answers, on_poll=None):
        self.answers = list(answers)
        self.on_poll = on_poll
        self.polls = 0
        self.prompts = []

    def wait(self, prompt):
        self.prompts.append(prompt)
        return self.answers.pop(0)

    def poll(self):
        self.polls += 1
        return self.on_poll(self.polls) if self.on_poll else None


class FakeClock:
    """A loop clock that advances only when the loop sleeps or the test says so (``t += s``).

    Passed as ``clock=clock, sleep=clock.sleep``, it makes the loop's deadlines, overruns and
    watchdog a matter of logic, not of how busy the machine is.
    """

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t

    def sleep(self, seconds):
        self.t += seconds


def torque_is_off(emu) -> bool:
    return all(emu.get(i, "torque_enable") == 0 for i in emu.tables)


def settled(emu) -> None:
    """Return once the emulator has handled every byte sent to it so far.

    Packets are handled in the order they arrive, so a ping answered means all before it
    were handled (the ping is not a write: ``emu.write_packets()`` is unchanged).
    """
    bus = DynamixelBus(BusConfig(port=emu.path, ids=tuple(emu.tables), name="settle"))
    bus.connect(check_models=False)
    try:
        bus.ping(next(iter(emu.tables)))
    finally:
        bus.close()


@pytest.fixture
def emulated_bus(monkeypatch):
    """Factory: ``emulated_bus(ids, **kw)`` -> a running :class:`EmulatedXM430Bus`.

    While the test runs, the SDK allows :data:`EMULATED_LATENCY_MS` of USB latency in its
    status-packet timeouts (a missing packet is still detected, only later; checked by
    ``test_bus.py::test_only_emulated_buses_get_a_wider_packet_timeout``).
    """
    monkeypatch.setattr(sdk_port, "LATENCY_TIMER", EMULATED_LATENCY_MS)
    buses = []

    def make(ids=FOLLOWER_IDS, **kwargs):
        bus = EmulatedXM430Bus(ids, **kwargs)
        buses.append(bus)
        return bus

    yield make
    for bus in buses:
        bus.close()


@pytest.fixture
def calibration_files(tmp_path):
    follower = save_calibration(tmp_path / "follower.json", make_calibration(FOLLOWER_IDS))
    leader = save_calibration(tmp_path / "leader.json", make_calibration(LEADER_IDS, arm="leader"))
    return follower, leader


@pytest.fixture(scope="session")
def video_file(tmp_path_factory) -> Path:
    """A 12-frame 160x120 MJPG video: left half pure red, right half pure blue (BGR on disk)."""
    path = tmp_path_factory.mktemp("video") / "belt.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (160, 120))
    assert writer.isOpened()
    for k in range(12):
        frame = np.zeros((120, 160, 3), np.uint8)
        frame[:, :80] = (0, 0, 255)   # red in BGR
        frame[:, 80:] = (255, 0, 0)   # blue in BGR
        frame[:8, :8] = 10 * k        # a frame counter in the corner
        writer.write(frame)
    writer.release()
    return path


@pytest.fixture
def ctrl_c():
    """Make SIGINT raise KeyboardInterrupt, as at a terminal.

    A shell starts background jobs (CI runners, `cmd &`) with SIGINT ignored, and Python
    then keeps it ignored; the Ctrl-C tests need the interactive behaviour.
    """
    import signal

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)
