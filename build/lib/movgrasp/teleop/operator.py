"""Scripted human operator on the leader arm (paper Sec. IV-A/B: teleoperated teaching).

It plays the person who teaches by moving the leader arm while watching the follower
and the belt: it **sees** the object with a reaction delay and some noise, **waits** for
it to approach, **reaches** to intercept it, follows it, **closes the gripper when the
object looks centred between the fingers** (so closing depends on what is seen, not on
elapsed time), **lifts**, and **returns** to the initial posture
inside the 14 s episode.

Human variability (all per episode, from the seed):

* reaction delay: mean ``reaction_delay_s`` with jitter ``reaction_jitter_s``;
* movement speed: reach and return durations scaled by ``1 + N(0, speed_cv)`` (and by
  ``reference_rpm / rpm``, at least 0.5: a person moves faster for a faster belt);
* grasp timing: closing as if the object were ``grasp_timing_sd_s * N(0, 1)`` seconds
  ahead (early) or behind (late);
* posture: a constant hand offset ``N(0, posture_noise_m)`` per axis during the grasp and
  ``N(0, home_noise_rad)`` on the final posture.

The ``manual`` setting (the conventional method's 27 demonstrations taught at speed)
grows timing and posture errors with belt speed: every error scale is multiplied by
``1 + speed_error_gain * (v / v_ref - 1)`` where ``v_ref`` is the 50 rpm belt speed.
Commands are what the leader arm sends: joint angles and the gripper open/close target.
"""

from __future__ import annotations

import math
import zlib
from collections import deque
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from movgrasp.configs import config_from_mapping
from movgrasp.errors import ConfigError
from movgrasp.teleop.ideal import HOME
from movgrasp.robot.kinematics import forward, inverse_down


@dataclass
class OperatorConfig:
    """Mirrors ``conf/operator/<name>.yaml``; every field has a one-line rationale there."""

    name: str = "careful"
    reaction_delay_s: float = 0.2
    reaction_jitter_s: float = 0.03
    perception_noise_m: float = 0.001
    velocity_window_s: float = 0.5
    prediction_gain: float = 1.0
    reach_lead_s: float = 1.4
    reach_time_s: float = 0.9
    speed_cv: float = 0.08
    hover_height_m: float = 0.05
    meet_x_m: float = -0.03
    blend_distance_m: float = 0.06
    hand_time_constant_s: float = 0.08
    descend_tol_m: float = 0.012
    descend_step_m: float = 0.025
    close_tol_m: float = 0.010
    close_tol_z_m: float = 0.012
    descend_blend: float = 0.6
    grasp_timing_sd_s: float = 0.02
    posture_noise_m: float = 0.0015
    home_noise_rad: float = 0.01
    close_steps: int = 4
    lift_height_m: float = 0.08
    lift_inward_m: float = 0.05
    lift_steps: int = 6
    return_time_s: float = 1.6
    give_up_x_m: float = 0.14
    speed_error_gain: float = 0.0
    reference_rpm: float = 50.0
    gripper_open: float = 0.017
    gripper_close: float = -0.010
    min_grasp_z_m: float = 0.017
    control_dt_s: float = 0.1

    def validate(self, where: str = "operator") -> "OperatorConfig":
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("name",):
                if not isinstance(value, str) or not value:
                    raise ConfigError(f"{where}.name must be a non-empty string")
                continue
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ConfigError(f"{where}.{f.name} must be a finite number, got {value!r}")
        nonneg = ("reaction_jitter_s", "perception_noise_m", "speed_cv", "grasp_timing_sd_s", "posture_noise_m",
                  "home_noise_rad", "speed_error_gain", "lift_inward_m")
        for key in nonneg:
            if getattr(self, key) < 0:
                raise ConfigError(f"{where}.{key} must be >= 0, got {getattr(self, key)!r}")
        for f in fields(self):
            if f.name in nonneg or f.name in ("name", "meet_x_m", "give_up_x_m", "gripper_open", "gripper_close", "prediction_gain"):
                continue
            if getattr(self, f.name) <= 0:
                raise ConfigError(f"{where}.{f.name} must be > 0, got {getattr(self, f.name)!r}")
        if self.gripper_close >= self.gripper_open:
            raise ConfigError(f"{where}.gripper_close must be below {where}.gripper_open")
        return self

    @classmethod
    def from_dict(cls, values: dict[str, Any], where: str = "operator") -> "OperatorConfig":
        """Build from the plain ``operator.<name>`` mapping (``where``); unknown keys and wrong types are errors."""
        return config_from_mapping(cls, values, where).validate(where)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)


class ScriptedOperator:
    """``reset(seed, belt_rpm_hint)`` then ``act(obs, info) -> command`` each step.

    It reads only what a person at the leader arm perceives: the object's position (from
    ``info["object_pos"]``, delayed by the reaction time and with noise; a person does not
    see velocities, it estimates them from the seen positions) and the follower's posture
    (from the measured joints, same delay). The object's resting height is known.
    """

    def __init__(self, config: OperatorConfig | None = None, robot=None, env=None) -> None:
        self.config = (config or OperatorConfig()).validate()
        self.robot = robot
        self._env = env
        self.reset(0)

    @classmethod
    def for_env(cls, env, config: OperatorConfig | None = None) -> "ScriptedOperator":
        """Bind to ``env``: the follower's servo model and the object it is shown."""
        return cls(config, env.unwrapped.robot, env.unwrapped)

    def reset(self, seed: int, belt_rpm: float | None = None) -> None:
        c = self.config
        rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(c.name.encode())])
        self.rng = rng
        rpm = c.reference_rpm if belt_rpm is None else belt_rpm
        self.error_scale = max(0.0, 1.0 + c.speed_error_gain * (rpm / c.reference_rpm - 1.0))
        k = self.error_scale
        self.delay_s = max(0.05, c.reaction_delay_s + c.reaction_jitter_s * k * float(rng.standard_normal()))
        # movement durations: shorter on a faster belt (a person hurries), varied per trial
        hurry = min(1.0, max(0.5, c.reference_rpm / rpm))
        self.speed = hurry * max(0.5, 1.0 + c.speed_cv * k * float(rng.standard_normal()))
        self.timing_s = c.grasp_timing_sd_s * k * float(rng.standard_normal())
        self.posture = c.posture_noise_m * k * rng.standard_normal(3)
        self.home = HOME + c.home_noise_rad * k * rng.standard_normal(4)
        self._noise_rng = np.random.default_rng(rng.integers(2**32))
        self._seen: deque[tuple[float, np.ndarray, np.ndarray]] = deque()
        self.phase = "wait"
        self._count = 0
        self._t0 = None
        self._q = HOME.copy()
        self._cmd_q = HOME.copy()
        self._target = None
        self._z = None
        self.closed_at: float | None = None
        self.last_centring = None  # (|dx|, |dy|), |dz| as last seen while tracking (diagnostics)
        self.reach_started_at: float | None = None

    # --- perception -------------------------------------------------------------------
    def _perceive(self, t: float, obj: np.ndarray, joints: np.ndarray):
        noisy = obj + self.config.perception_noise_m * self._noise_rng.standard_normal(3)
        self._seen.append((t, noisy, np.asarray(joints[:4], dtype=float).copy()))
        # what is seen now happened delay_s ago
        visible = [s for s in self._seen if s[0] <= t - self.delay_s + 1e-9]
        while len(self._seen) > 2 and self._seen[1][0] <= t - self.delay_s - self.config.velocity_window_s - 0.2:
            self._seen.popleft()
        if not visible:
            return None
        t_s, p_s, q_s = visible[-1]
        window = [s for s in visible if s[0] >= t_s - self.config.velocity_window_s - 1e-9]
        if len(window) >= 2:
            # a person's sense of where and how fast: a straight-line fit over the window
            ts = np.array([s[0] for s in window]) - t_s
            ps = np.array([s[1] for s in window])
            a = np.vstack([np.ones_like(ts), ts]).T
            coef, *_ = np.linalg.lstsq(a, ps, rcond=None)
            p_s, v = coef[0], coef[1]
        else:
            v = np.zeros(3)
        # the person extrapolates over its own delay (prediction_gain < 1: under-compensates)
        lag = (t - t_s) * self.config.prediction_gain
        p_now = p_s + v * lag
        ee_seen = forward(q_s)
        return p_now, v, ee_seen, lag

    # --- commands ---------------------------------------------------------------------
    def _joints_for(self, target: np.ndarray) -> np.ndarray:
        q = inverse_down(target).q
        if self.robot is not None:
            q = q + self.robot.static_sag(q)
        return q

    def _hand(self, q_target: np.ndarray) -> np.ndarray:
        """The person's hand on the leader arm follows its intent with a small lag."""
        a = 1.0 - math.exp(-self.config.control_dt_s / self.config.hand_time_constant_s)
        self._cmd_q = self._cmd_q + a * (q_target - self._cmd_q)
        return self._cmd_q

    def act(self, obs: dict, info: dict) -> np.ndarray:
        c = self.config
        t = float(info["time"])
        joints = np.asarray(obs["joints"], dtype=float)
        seen = self._perceive(t, np.asarray(info["object_pos"], dtype=float), joints)
        grip = c.gripper_close if self.closed_at is not None else c.gripper_open
        if seen is None:
            return np.append(self._hand(HOME), grip).astype(np.float32)
        p, v, ee_seen, lag = seen
        if self._env is not None:
            self.robot = self._env.robot
        offset = 0.0 if self._env is None else self._env.object_spec.grasp_offset
        grasp_z = max(p[2] + offset, c.min_grasp_z_m)
        step = c.control_dt_s
        # aims ahead by one step plus its own hand lag (a person leads a moving target)
        pred = p + v * (step + c.hand_time_constant_s)
        pred[2] = grasp_z

        if self.phase == "wait":
            speed = max(v[0], 1e-3)
            time_to_meet = (c.meet_x_m - p[0]) / speed
            moving = v[0] > 0.02
            if moving and time_to_meet < c.reach_lead_s:
                self.phase = "reach"
                self._t0 = t
                self._from_q = self._cmd_q.copy()
                self.reach_started_at = t
            else:
                return np.append(self._hand(HOME), grip).astype(np.float32)

        if p[0] > c.give_up_x_m and self.phase in ("reach", "track"):
            self._begin_return(t)

        if self.phase in ("reach", "track"):
            hover = np.array([c.meet_x_m, pred[1], grasp_z + c.hover_height_m]) + self.posture
            w = (pred[0] - (c.meet_x_m - c.blend_distance_m)) / c.blend_distance_m
            w = float(np.clip(w, 0.0, 1.0))
            w = w * w * (3 - 2 * w)
            xy = (1 - w) * hover[:2] + w * (pred[:2] + self.posture[:2])
            err_xy = float(np.linalg.norm(ee_seen[:2] - (p[:2] - v[:2] * lag + self.posture[:2])))  # as seen
            if self._z is None:
                self._z = hover[2]
            if self.phase == "reach" and w >= c.descend_blend and err_xy < c.descend_tol_m:
                self.phase = "track"
            if self.phase == "track":
                self._z = max(grasp_z + self.posture[2], self._z - c.descend_step_m)
            else:
                self._z = hover[2]
            q_goal = self._joints_for(np.array([xy[0], xy[1], self._z]))
            if self.phase == "reach":
                s = _min_jerk((t - self._t0) / (c.reach_time_s * self.speed))
                q_goal = (1 - s) * self._from_q + s * q_goal
                self._cmd_q = q_goal.copy()  # a deliberate reach: the hand is the plan
                q = q_goal
            else:
                q = self._hand(q_goal)
            if self.phase == "track":
                # centred as seen: the seen object (shifted by the timing error) vs the seen gripper
                # (the person believes its hand is on target: its posture bias is not seen)
                p_seen = p - v * lag + v * self.timing_s + self.posture
                dx = np.abs(ee_seen[:2] - p_seen[:2])
                dz = abs(ee_seen[2] - (grasp_z + self.posture[2]))
                self.last_centring = (dx, dz)
                if dx.max() < c.close_tol_m and dz < c.close_tol_z_m:
                    self.phase = "close"
                    self._count = 0
                    self.closed_at = t
                    grip = c.gripper_close
            return np.append(q, grip).astype(np.float32)

        if self.phase == "close":
            self._count += 1
            q = self._hand(self._joints_for(np.array([pred[0], pred[1], grasp_z + self.posture[2]]) + (*self.posture[:2], 0)))
            if self._count >= c.close_steps:
                self.phase = "lift"
                self._count = 0
                self._lift_from = forward(self._cmd_q - (self.robot.static_sag(self._cmd_q) if self.robot else 0))
            return np.append(q, c.gripper_close).astype(np.float32)

        if self.phase == "lift":
            self._count += 1
            s = _min_jerk(self._count / c.lift_steps)
            start = self._lift_from
            r = math.hypot(start[0], start[1])
            inward = start[:2] * (max(r - c.lift_inward_m * s, 0.08) / r)
            q = self._hand(self._joints_for(np.array([inward[0], inward[1], start[2] + c.lift_height_m * s])))
            if self._count >= c.lift_steps:
                self._begin_return(t)
            return np.append(q, c.gripper_close).astype(np.float32)

        # return, then hold the initial posture
        s = _min_jerk((t - self._t0) / (c.return_time_s * self.speed))
        q = (1 - s) * self._from_q + s * self.home
        self._cmd_q = q.copy()
        return np.append(q, grip).astype(np.float32)

    def _begin_return(self, t: float) -> None:
        self.phase = "return"
        self._t0 = t
        self._from_q = self._cmd_q.copy()
