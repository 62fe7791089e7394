"""A gymnasium env over the real follower arm and camera, with the twin's API.

``HardwareGraspEnv`` has the same ``reset``/``step`` signatures, observation dict and
action as :class:`movgrasp.world.ConveyorGraspEnv`, so the closed-loop evaluator runs
on it unchanged; it runs in real time at 10 Hz.

=========  ===============================  ============================================
space      shape / dtype                    meaning
=========  ===============================  ============================================
action     float32 [5]                      joint targets j1..j4 [rad], gripper [m];
                                            clipped to the calibrated limits and max_step
image      uint8 [64, 128, 3]               camera frame, RGB (CameraConfig)
joints     float32 [5]                      measured follower joints
=========  ===============================  ============================================

Start: ``reset`` connects (first time), asks the operator to set the lane, belt and
object (``TrialOperator.prepare``), moves the arm to ``home`` at no more than
``max_step`` per step, then reads the first observation. Step: the action is sent,
the loop sleeps to the next 0.1 s tick, then the next observation is read (at step t
the observation is read, then command t is sent -- the raw-log order). End:
truncated after ``max_steps``; the operator then enters success (and a failure
label) per trial (``TrialOperator.judge``), reported as ``info["is_success"]`` and
``info["failure"]`` of the last step. Never terminated early.

Watchdog: an action that arrives more than ``watchdog_s`` after the observation it
answers (the step overran its period) is not sent; the arm holds its present
position for that step and ``info["held"]`` is True. Overruns are counted and logged.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from movgrasp.errors import ConfigError, HardwareError
from movgrasp.robot.realtime import LoopTimer, move_to
from movgrasp.vocabulary import FAILURE_LABELS, IMAGE_SHAPE

log = logging.getLogger("movgrasp.hardware")


class TrialOperator(Protocol):
    """The person at the belt: sets up each trial and says whether it succeeded."""

    def prepare(self, trial: dict[str, Any]) -> None: ...

    def judge(self, trial: dict[str, Any]) -> tuple[bool, str]: ...


class KeyboardOperator:
    """Asks on the terminal (``input_fn`` injectable)."""

    def __init__(self, input_fn: Callable[[str], str] = input) -> None:
        self.input_fn = input_fn

    def prepare(self, trial: dict[str, Any]) -> None:
        event = trial.get("event")
        self.input_fn(
            f"Trial {trial.get('trial', '?')}: lane {trial.get('lane', '?')}, belt {trial.get('profile', '?')}, "
            f"object {trial.get('object', '?')}{f', event {event}' if event not in (None, 'none') else ''} "
            "-- set the belt, place the object, press Enter to start "
        )

    def judge(self, trial: dict[str, Any]) -> tuple[bool, str]:
        while True:
            answer = self.input_fn("Grasp succeeded? [y/n] ").strip().lower()
            if answer in ("y", "yes"):
                return True, ""
            if answer in ("n", "no"):
                break
        while True:
            # nan_action (the last label) is the control loop's own; the prompt does not offer it.
            label = self.input_fn(f"Failure label ({'/'.join(FAILURE_LABELS[:-1])}, Enter = none) ").strip()
            if label in ("",) + FAILURE_LABELS:
                return False, label


class CallbackOperator:
    """An operator from two callables (``judge`` returns a bool or ``(bool, label)``)."""

    def __init__(self, judge: Callable[[dict], Any], prepare: Callable[[dict], None] | None = None) -> None:
        self._judge = judge
        self._prepare = prepare

    def prepare(self, trial: dict[str, Any]) -> None:
        if self._prepare is not None:
            self._prepare(trial)

    def judge(self, trial: dict[str, Any]) -> tuple[bool, str]:
        result = self._judge(trial)
        if isinstance(result, tuple):
            return bool(result[0]), str(result[1])
        return bool(result), ""


@dataclass
class HardwareEnvConfig:
    """conf/robot/hardware.yaml: ``env``."""

    period_s: float = 0.1                 # control period (10 Hz, paper Sec. IV)
    max_steps: int = 140                  # 14 s trials, as the twin
    watchdog_s: float = 0.1               # an action later than this after its observation is not sent
    home: tuple[float, ...] = (0.0, -1.05, 0.35, 0.70, 0.017)  # twin's "home" keyframe (ROBOTIS init, gripper open)
    home_tolerance: float = 0.03          # reset waits until every joint is this close to home
    home_timeout_s: float = 10.0          # ... or fails after this long
    pad_gap_zero_m: float = 0.040         # finger-pad gap at gripper travel 0 (gap = this + 2 q, twin MJCF)

    def __post_init__(self) -> None:
        self.home = tuple(float(v) for v in self.home)
        if len(self.home) != 5:
            raise ConfigError(f"env.home must have 5 values (j1..j4 rad, gripper m), got {list(self.home)}")
        if not self.period_s > 0 or self.max_steps < 1 or not self.watchdog_s > 0:
            raise ConfigError("env.period_s and env.watchdog_s must be > 0 and env.max_steps >= 1")


def _nominal_rpm(profile) -> float:
    """Belt speed the operator was asked to set, when the profile names one (else NaN)."""
    if isinstance(profile, str) and profile.startswith("fixed-"):   # a grid condition, e.g. fixed-50
        try:
            return float(profile[len("fixed-"):])
        except ValueError:
            return float("nan")
    for key in ("rpm", "belt_rpm", "start_rpm"):
        value = profile.get(key) if isinstance(profile, dict) else getattr(profile, key, None)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    return float("nan")


def _spaces(lower: np.ndarray, upper: np.ndarray, image_shape):
    from gymnasium import spaces

    return (
        spaces.Dict({
            "image": spaces.Box(0, 255, shape=tuple(image_shape), dtype=np.uint8),
            "joints": spaces.Box(-np.inf, np.inf, shape=(len(lower),), dtype=np.float32),
        }),
        spaces.Box(lower.astype(np.float32), upper.astype(np.float32), dtype=np.float32),
    )


try:
    import gymnasium as _gym

    _EnvBase = _gym.Env
except ImportError:  # pragma: no cover
    _EnvBase = object


class HardwareGraspEnv(_EnvBase):
    """Real-time env over a connected-on-demand follower (with its camera)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, robot, config: HardwareEnvConfig | None = None, operator: TrialOperator | None = None,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep) -> None:
        self.robot = robot
        self.config = config or HardwareEnvConfig()
        self.operator = operator or KeyboardOperator()
        self.render_mode = "rgb_array"
        self.timer = LoopTimer(self.config.period_s, clock, sleep, name="hardware env")
        image = robot.observation_features.get("image", {"shape": IMAGE_SHAPE})["shape"]
        self.observation_space, self.action_space = _spaces(robot.joint_low, robot.joint_high, image)
        self._obs: dict[str, np.ndarray] | None = None
        self._step = 0
        self._trial: dict[str, Any] = {}
        self.trials = 0
        self.held_steps = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        self._trial = {
            "trial": options.get("trial", self.trials), "seed": seed, "lane": options.get("lane"),
            "profile": options.get("profile"), "object": options.get("object"), "event": options.get("event"),
            "task": options.get("task"),
        }
        self.trials += 1
        if not self.robot.is_connected:
            self.robot.connect()
        self.operator.prepare(self._trial)
        move_to(self.robot, self.config.home, self.config.home_tolerance, self.config.home_timeout_s, self.timer)
        self._step = 0
        self.held_steps = 0
        self.timer.overruns = 0
        self._obs = self.robot.observe()
        self.timer.start()
        return self._obs, self._info(False, None, held=False)

    def step(self, action):
        if self._obs is None:
            raise HardwareError("hardware env: step() before reset()")
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        nan_action = not np.isfinite(action).all()
        held = nan_action or self.timer.elapsed_in_step() > self.config.watchdog_s
        if held:
            self.held_steps += 1
            log.warning("hardware env: step %d %s; holding position", self._step,
                        "got a NaN/Inf action" if nan_action else "overran its period")
            sent = self.robot.hold()
        else:
            sent = self.robot.send(action)
        self.timer.wait()
        self._obs = self.robot.observe()
        self._step += 1
        truncated = self._step >= self.config.max_steps
        info = self._info(False, sent, held=held)
        if nan_action:
            info["failure"] = "nan_action"
        if truncated:
            self.robot.hold()
            success, failure = self.operator.judge(dict(self._trial, steps=self._step))
            info["is_success"] = bool(success)
            info["failure"] = "" if success else (failure or info["failure"])
        return self._obs, 0.0, False, truncated, info

    def _info(self, success: bool, sent, held: bool) -> dict[str, Any]:
        """The world's info keys; what only the simulator knows (object state, tool
        position) is NaN or False, success and failure come from the operator."""
        nan3 = np.full(3, np.nan)
        return {
            "is_success": success,
            "failure": "",
            "time": self._step * self.config.period_s,
            "belt_rpm": _nominal_rpm(self._trial.get("profile")),
            "object_pos": nan3,
            "object_vel": nan3.copy(),
            "ee_pos": nan3.copy(),
            "gripper_opening": float(self.config.pad_gap_zero_m + 2.0 * float(self._obs["joints"][4])),
            "object_between_fingers": False,
            "object_height": float("nan"),
            "object_tipped": False,
            "object_on_belt": True,
            "lane_y": float("nan"),
            "joints": self._obs["joints"].copy(),
            "command_sent": None if sent is None else np.asarray(sent, dtype=np.float32),
            "held": held,
            "overruns": self.timer.overruns,
            "held_steps": self.held_steps,
            "backend": "hardware",
        }

    def render(self):
        return None if self._obs is None else self._obs["image"]

    def close(self) -> None:
        self.robot.disconnect()
