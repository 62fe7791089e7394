"""Real-time loop helpers for the hardware: the fixed-rate clock, a rate-limited move, signals.

Used by the hardware env (:mod:`movgrasp.robot.hardware_env`), the follower's shutdown
(:mod:`movgrasp.robot.dynamixel.follower`), leader-follower recording
(:mod:`movgrasp.teleop.leader_follower`) and the evaluate stage on hardware. Nothing here
needs ``dynamixel_sdk`` or a serial port.

* :class:`LoopTimer`: the 10 Hz tick, with overruns counted and logged.
* :func:`move_to`: drive a robot to a pose through its clipped ``send``.
* :func:`deferred_signals`: hold back Ctrl-C and SIGTERM while torque is switched off.
* :func:`sigterm_exits`: SIGTERM raises ``SystemExit(143)``, so ``finally`` blocks run.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
import time
from typing import Callable

import numpy as np

from movgrasp.errors import ConfigError, HardwareError

log = logging.getLogger("movgrasp.hardware")


class LoopTimer:
    """Fixed-rate loop clock that reports overruns (LeRobot's record loop, 10 Hz here).

    ``start()`` sets tick 0; ``wait()`` sleeps to the next tick and returns its time.
    A step that ends after its tick is an overrun: it is counted, logged, and the next
    tick is rescheduled one period from now (no burst of catch-up steps).
    """

    def __init__(self, period_s: float, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep, name: str = "control loop") -> None:
        if not period_s > 0:
            raise ConfigError(f"period_s must be > 0, got {period_s}")
        self.period_s = period_s
        self.clock = clock
        self.sleep = sleep
        self.name = name
        self.tick = 0.0
        self.start_time = 0.0
        self.overruns = 0
        self.worst_s = 0.0
        self.steps = 0

    def start(self) -> float:
        self.start_time = self.tick = self.clock()
        self.steps = 0
        return self.tick

    def elapsed_in_step(self) -> float:
        return self.clock() - self.tick

    def wait(self) -> float:
        self.steps += 1
        deadline = self.tick + self.period_s
        now = self.clock()
        if now > deadline:
            late = now - deadline
            self.overruns += 1
            self.worst_s = max(self.worst_s, late)
            log.warning("%s: step %d overran its %.0f ms period by %.1f ms", self.name, self.steps,
                        self.period_s * 1e3, late * 1e3)
            self.tick = now
        else:
            self.sleep(deadline - now)
            self.tick = deadline
        return self.tick


def move_to(robot, target, tolerance: float, timeout_s: float, timer: LoopTimer) -> np.ndarray:
    """Drive ``robot`` to ``target`` through its rate-limited ``send``; returns the joints reached."""
    target = np.asarray(target, dtype=np.float64)
    sent_target = np.clip(target, robot.joint_low, robot.joint_high)
    timer.start()
    deadline = timer.clock() + timeout_s
    while True:
        joints = robot.read_joints()
        if robot.dry_run or np.max(np.abs(joints - sent_target)) <= tolerance:
            return joints
        if timer.clock() > deadline:
            worst = int(np.argmax(np.abs(joints - sent_target)))
            raise HardwareError(
                f"{robot.config.bus.name}: joint {robot.joint_names[worst]} did not reach {sent_target[worst]:+.3f} "
                f"within {timeout_s:g} s (at {joints[worst]:+.3f}): check for an obstacle or a servo in error"
            )
        robot.send(target)
        timer.wait()


#: Signals held back while torque is being switched off.
DEFERRED_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def deferred_signals():
    """Hold back Ctrl-C and SIGTERM while the body runs (main thread only), then deliver them."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, frame: pending.append(signum)) for sig in DEFERRED_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)
        for sig in dict.fromkeys(pending):
            signal.raise_signal(sig)


@contextlib.contextmanager
def sigterm_exits():
    """While the body runs (main thread only), SIGTERM raises ``SystemExit(143)``.

    By default SIGTERM ends the process at once, skipping ``finally`` blocks and
    ``atexit``; raised as an exception it unwinds like Ctrl-C does, so the callers'
    ``finally`` blocks switch torque off before the process exits with status 143.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame):
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)
