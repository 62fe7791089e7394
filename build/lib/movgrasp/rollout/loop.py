"""The closed-loop control loop, independent of the backend (paper section III-B, V).

At each 10 Hz control step ``t`` the loop reads the observation (camera frame i_t and
measured joints a_t), asks the policy for the next joint command â_{t+1}, clips it to
the arm's joint limits and to a maximum change per step, and sends it with
``env.step``. Any environment with the gymnasium API works: the MuJoCo twin
(``movgrasp.world.ConveyorGraspEnv``) now, a hardware robot behind the same API later.
The joint limits are the env's ``action_space`` bounds (the world reads them from its
MJCF actuator ``ctrlrange``); they are never repeated here.

A policy is anything with the :class:`PolicyLike` protocol: ``movgrasp.models.Policy``,
or a ground-truth controller wrapped to it.

Per step the loop records the observation's joints, the policy's raw command, the
command actually sent (after clipping) and the env's ``info`` (see
:data:`INFO_KEYS`); camera frames only when asked. A policy that returns a
non-finite command stops its trial, labelled ``nan_action``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np

from movgrasp.errors import ConfigError

#: ``info`` entries recorded at every step (the world's info contract), with their dtype.
INFO_KEYS: dict[str, Any] = {
    "is_success": bool,
    "time": np.float64,
    "belt_rpm": np.float64,
    "object_pos": np.float64,
    "object_vel": np.float64,
    "ee_pos": np.float64,
    "gripper_opening": np.float64,
    "object_between_fingers": bool,
    "object_height": np.float64,
    "object_tipped": bool,
    "object_on_belt": bool,
    "lane_y": np.float64,
}
#: Recorded when the env provides them. ``failure``: the env's own failure label (on the
#: hardware backend the operator's judgement, ``movgrasp.robot.hardware_env``).
OPTIONAL_INFO_KEYS: dict[str, Any] = {"released": bool, "failure": str}


@runtime_checkable
class PolicyLike(Protocol):
    """What the loop needs from a policy (``movgrasp.models.Policy`` has it).

    ``reset(batch_size)`` starts ``batch_size`` independent trials; ``step(image,
    joints)`` takes uint8 [B, H, W, 3] frames and float32 [B, J] joints (or unbatched
    [H, W, 3] and [J]) in real units and returns the next command with the same
    leading shape.

    Two optional hooks serve ground-truth controllers (which read the simulator's state,
    never the camera): ``bind_envs(envs)`` is called after the envs are reset, and
    ``observe_info(infos)`` before every ``step`` with the current ``info`` of each row.
    """

    def reset(self, batch_size: int = 1) -> None: ...

    def step(self, image: np.ndarray, joints: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class LoopConfig:
    """Settings of the control loop (``conf/eval/default.yaml``: ``max_step_change``, ``record_images``)."""

    #: Largest change of each command entry from one step to the next (j1..j4 [rad], gripper [m]).
    #: The first step is measured from the measured joints at reset.
    max_step_change: tuple[float, ...] = (0.35, 0.35, 0.35, 0.35, 0.03)
    #: Keep every step's camera frame in the log (videos, filmstrips).
    record_images: bool = False

    def validate(self, joint_dim: int, key: str = "eval.max_step_change") -> np.ndarray:
        change = np.asarray(self.max_step_change, dtype=np.float64)
        if change.shape != (joint_dim,):
            raise ConfigError(f"{key}: expected {joint_dim} values (one per command entry), got {list(self.max_step_change)}")
        if not np.all(np.isfinite(change)) or np.any(change <= 0):
            raise ConfigError(f"{key}: every value must be a positive number, got {list(self.max_step_change)}")
        return change


def command_limits(env: Any) -> tuple[np.ndarray, np.ndarray]:
    """The arm's command bounds: the env's ``action_space`` low and high (from its MJCF)."""
    space = getattr(env, "action_space", None)
    if space is None or not hasattr(space, "low") or not hasattr(space, "high"):
        raise ConfigError(f"{type(env).__name__}: the env has no bounded action_space to clip commands to")
    return np.asarray(space.low, dtype=np.float64), np.asarray(space.high, dtype=np.float64)


def clip_command(
    raw: np.ndarray, previous: np.ndarray, low: np.ndarray, high: np.ndarray, max_change: np.ndarray
) -> np.ndarray:
    """Clip ``raw`` to ``previous ± max_change``, then to the joint limits ``[low, high]``."""
    limited = np.clip(np.asarray(raw, dtype=np.float64), previous - max_change, previous + max_change)
    return np.clip(limited, low, high)


@dataclass
class TrialLog:
    """Everything recorded in one trial; arrays have one row per control step taken.

    ``joints[t]`` and ``images[t]`` are the observation read at step t, ``raw_commands[t]``
    the policy's output, ``commands[t]`` what was sent, ``info[k][t]`` the env's info
    after that step.
    """

    joints: np.ndarray
    raw_commands: np.ndarray
    commands: np.ndarray
    info: dict[str, np.ndarray]
    images: np.ndarray | None = None
    nan_action: bool = False
    success: bool = False
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return int(self.commands.shape[0])

    @property
    def episode_time(self) -> float:
        times = self.info.get("time")
        return float(times[-1]) if times is not None and len(times) else 0.0


class StepRecorder:
    """Collects one trial's steps; :meth:`finish` turns them into a :class:`TrialLog`."""

    def __init__(self, record_images: bool) -> None:
        self.record_images = record_images
        self.joints: list[np.ndarray] = []
        self.raw: list[np.ndarray] = []
        self.sent: list[np.ndarray] = []
        self.images: list[np.ndarray] = []
        self.info: dict[str, list] = {k: [] for k in INFO_KEYS}
        self.optional: dict[str, list] = {k: [] for k in OPTIONAL_INFO_KEYS}
        self.nan_action = False
        self.last_info: Mapping[str, Any] | None = None

    def observe(self, obs: Mapping[str, np.ndarray]) -> None:
        self.joints.append(np.array(obs["joints"], dtype=np.float32))
        if self.record_images:
            self.images.append(np.array(obs["image"], dtype=np.uint8))

    def command(self, raw: np.ndarray, sent: np.ndarray | None) -> None:
        self.raw.append(np.array(raw, dtype=np.float32))
        if sent is not None:
            self.sent.append(np.array(sent, dtype=np.float32))

    def stepped(self, info: Mapping[str, Any]) -> None:
        self.last_info = info
        for key in INFO_KEYS:
            if key not in info:
                raise ConfigError(f"env info: missing key {key!r} (the world's info contract lists {', '.join(INFO_KEYS)})")
            self.info[key].append(np.asarray(info[key], dtype=INFO_KEYS[key]))
        for key, dtype in OPTIONAL_INFO_KEYS.items():
            if key in info:
                self.optional[key].append(np.asarray(info[key], dtype=dtype))

    def finish(self, meta: Mapping[str, Any] | None = None) -> TrialLog:
        n = len(self.sent)
        jdim = self.joints[0].shape[-1] if self.joints else 0
        info = {k: (np.stack(v[:n]) if n else np.zeros((0,), INFO_KEYS[k])) for k, v in self.info.items()}
        info.update({k: np.stack(v[:n]) for k, v in self.optional.items() if n and len(v) == n})
        success = bool(info["is_success"][-1]) if n and not self.nan_action else False
        images = np.stack(self.images[:n]) if (self.record_images and n) else None
        return TrialLog(
            joints=np.stack(self.joints[:n]) if n else np.zeros((0, jdim), np.float32),
            raw_commands=np.stack(self.raw[: len(self.raw)]) if self.raw else np.zeros((0, jdim), np.float32),
            commands=np.stack(self.sent) if n else np.zeros((0, jdim), np.float32),
            info=info,
            images=images,
            nan_action=self.nan_action,
            success=success,
            meta=dict(meta or {}),
        )


def bind_and_reset(policy: PolicyLike, envs: list[Any]) -> None:
    """Reset ``policy`` for ``len(envs)`` trials (after its optional ``bind_envs`` hook)."""
    if hasattr(policy, "bind_envs"):
        policy.bind_envs(envs)
    policy.reset(batch_size=len(envs))


def run_trial(
    env: Any,
    policy: PolicyLike,
    seed: int,
    options: Mapping[str, Any] | None,
    steps: int,
    cfg: LoopConfig = LoopConfig(),
    meta: Mapping[str, Any] | None = None,
) -> TrialLog:
    """Run one closed-loop trial of at most ``steps`` control steps on ``env``.

    The env is reset with ``seed`` and ``options`` (the trial's lane, belt profile,
    object, event); the policy with ``reset(batch_size=1)``. The trial ends after
    ``steps`` steps, when the env reports ``terminated`` or ``truncated``, or when the
    policy returns a non-finite command (``nan_action``; that command is not sent).
    """
    if steps < 1:
        raise ConfigError(f"episode_steps: expected at least 1 step, got {steps}")
    low, high = command_limits(env)
    max_change = cfg.validate(low.shape[0])
    obs, info = env.reset(seed=int(seed), options=dict(options or {}))
    bind_and_reset(policy, [env])
    recorder = StepRecorder(cfg.record_images)
    previous = np.asarray(obs["joints"], dtype=np.float64)
    for _ in range(steps):
        recorder.observe(obs)
        if hasattr(policy, "observe_info"):
            policy.observe_info([info])
        raw = np.asarray(policy.step(obs["image"], obs["joints"]), dtype=np.float32).reshape(-1)
        if raw.shape != low.shape:
            raise ConfigError(f"policy: step returned {raw.shape[0]} command entries, the env takes {low.shape[0]}")
        if not np.all(np.isfinite(raw)):
            recorder.command(raw, None)
            recorder.nan_action = True
            break
        sent = clip_command(raw, previous, low, high, max_change).astype(np.float32)
        recorder.command(raw, sent)
        obs, _, terminated, truncated, info = env.step(sent)
        recorder.stepped(info)
        previous = sent.astype(np.float64)
        if terminated or truncated:
            break
    return recorder.finish(meta)


__all__ = [
    "INFO_KEYS", "LoopConfig", "bind_and_reset", "PolicyLike", "StepRecorder", "TrialLog", "clip_command", "command_limits", "run_trial",
]
