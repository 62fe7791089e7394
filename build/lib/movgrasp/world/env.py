"""``ConveyorGraspEnv``: the paper's moving-object grasping task as a Gymnasium env.

Paper Sec. IV (Fig. 3): an object rides a conveyor left to right past a 4-DoF + gripper
arm; the robot reaches when the object approaches, grasps it and returns to its initial
posture. Camera frames 64x128 RGB and 5 joint angles at 10 Hz, 14 s per episode.

Action (float32 [5], one step = 0.1 s, held by the servos until the next step):

=====  ==========  =====  ==========================================
index  name        unit   range (read from the MJCF actuator ranges)
=====  ==========  =====  ==========================================
0      joint1      rad    -pi .. pi (base yaw)
1      joint2      rad    -1.5 .. 1.5 (shoulder pitch)
2      joint3      rad    -1.5 .. 1.4 (elbow pitch)
3      joint4      rad    -1.7 .. 1.97 (wrist pitch)
4      gripper     m      -0.010 .. 0.0175 finger-travel target (pad gap = 0.040 + 2 x)
=====  ==========  =====  ==========================================

Observation: ``{"image": uint8 (64, 128, 3) RGB from camera "overhead",
"joints": float32 (5,) measured joints in the units above}``.

Start: the arm at keyframe ``home`` (ROBOTIS init posture, gripper open); the object held
upright at ``object_start_x_m`` on the chosen lane, with a seeded jitter of position and
release time, then released onto the moving belt.

Episode end: never terminated; truncated after ``episode_steps`` (140 = 14 s).

Success (``info["is_success"]``): over the last ``success_window_s`` (1 s) the object was
between the fingers and lifted at least ``success_height_m`` (3 cm) above its resting
height on the belt. Reward is 1.0 on steps where that holds, else 0.0.

``reset`` options: ``lane`` (A-E, or a start position across the belt in metres: a number
or its decimal string), ``profile`` (a :class:`BeltProfile`, a condition name or a mapping for :meth:`BeltProfile.from_dict`), ``object`` (name in
:data:`~movgrasp.world.objects.OBJECTS`), ``event`` (None or a mapping, below),
``release_delay_steps`` (int >= 0: hold the object this many extra steps before release;
the paper's +10/+20 timing of the manual demonstrations).

Events: ``{"kind": "push", "time_s": t, "to_lane": "B"}`` pushes the object at its base
to another lane (upright, speed-capped); ``{"kind": "relocate", "time_s": t, "x_m": x}``
takes it off the belt and puts it back upstream at ``x`` (default the start position);
``{"kind": "roll", "speed_m_s": v}`` rolls a ball across the belt (toward the far wall,
from which it bounces back) at release.
"""

from __future__ import annotations

import math
from collections import deque
from importlib import resources
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from movgrasp.errors import ConfigError
from movgrasp.robot.mujoco_robot import MujocoRobot
from movgrasp.vocabulary import LANES
from movgrasp.world.config import WorldConfig
from movgrasp.world.objects import ObjectSpec, add_object, get_object, object_mass_scale
from movgrasp.world.profiles import BeltProfile

EVENT_KINDS = ("push", "relocate", "roll")
OPTION_KEYS = ("lane", "profile", "object", "event", "release_delay_steps")
ROLLING_OBJECTS = ("red_ball", "red_apple")
_PAD_HALF = (0.014, 0.010)  # pad half length along the tool, half width (m), from the MJCF


def scene_path() -> str:
    return str(resources.files("movgrasp.world") / "assets" / "scene.xml")


def build_model(object_name: str, config: WorldConfig) -> mujoco.MjModel:
    """Compile the scene with one object (the object is the only part added in code)."""
    obj = get_object(object_name)
    spec = mujoco.MjSpec.from_file(scene_path())
    add_object(spec, obj)
    home = spec.key("home")
    home.qpos = list(home.qpos) + [config.object_start_x_m, 0.17, obj.rest_height, 1, 0, 0, 0]
    home.mpos = [config.object_start_x_m, 0.17, obj.rest_height]
    home.mquat = [1, 0, 0, 0]
    model = spec.compile()
    model.opt.timestep = config.physics_dt_s
    object_mass_scale(model, obj)
    return model


class ConveyorGraspEnv(gym.Env):
    """Grasp an object riding a conveyor (see the module docstring for the tables)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, config: WorldConfig | None = None, render_mode: str | None = "rgb_array") -> None:
        self.config = (config or WorldConfig()).validate()
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        self.render_mode = render_mode
        self._models: dict[str, mujoco.MjModel] = {}
        self._renderers: dict[tuple[str, int, int], mujoco.Renderer] = {}
        self._load(self.config.default_object)
        low, high = self.robot.joint_low, self.robot.joint_high
        self.action_space = gym.spaces.Box(low, high, dtype=np.float32)
        margin = np.float32(0.1)
        self.observation_space = gym.spaces.Dict(
            {
                "image": gym.spaces.Box(0, 255, (self.config.image_height, self.config.image_width, 3), np.uint8),
                "joints": gym.spaces.Box(low - margin, high + margin, dtype=np.float32),
            }
        )
        self._window = max(1, int(round(self.config.success_window_s / self.config.control_dt_s)))
        # One control step: n_updates x (belt/event update, substeps_per_update physics steps).
        self._n_updates = self.config.control_substeps // self.config.substeps_per_update
        self._chunk_dt = self.config.substeps_per_update * self.config.physics_dt_s
        default = self.config.default_lane
        self._reset_state(default, self._lane_y(default), BeltProfile.from_condition(self.config.default_condition, 0), None, 0.0)

    # --- model handling --------------------------------------------------------------
    def _load(self, object_name: str) -> None:
        if object_name not in self._models:
            self._models[object_name] = build_model(object_name, self.config)
        self.model = self._models[object_name]
        self.data = mujoco.MjData(self.model)
        self.object_spec: ObjectSpec = get_object(object_name)
        self.object_name = object_name
        m = self.model
        self.robot = MujocoRobot(m, self.data)
        self._belt = m.geom("belt").id
        self._pads = {m.geom("pad_left").id, m.geom("pad_right").id}
        self._obj_body = m.body("object").id
        self._obj_geoms = {i for i in range(m.ngeom) if m.geom_bodyid[i] == self._obj_body}
        # Views kept for the per-update writes (the model and data outlive them).
        self._belt_vel = m.geom_surfacevel[self._belt]
        self._obj_xfrc = self.data.xfrc_applied[self._obj_body]
        self._obj_q = m.jnt_qposadr[m.joint("object").id]
        self._obj_v = m.jnt_dofadr[m.joint("object").id]
        self._hold = m.equality("hold").id
        self._ee = m.site("ee").id
        self._pad_sites = (m.site("pad_left").id, m.site("pad_right").id)
        self._key = m.key("home").id

    def _renderer(self, height: int, width: int) -> mujoco.Renderer:
        key = (self.object_name, height, width)
        if key not in self._renderers:
            self._renderers[key] = mujoco.Renderer(self.model, height, width)
        return self._renderers[key]

    # --- gymnasium API ---------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(OPTION_KEYS))
        if unknown:
            raise ConfigError(f"reset options: unknown key(s) {unknown}; allowed: {list(OPTION_KEYS)}")
        lane = options.get("lane") or self.config.default_lane
        lane_y = self._lane_y(lane)
        object_name = options.get("object") or self.config.default_object
        get_object(object_name)
        profile = self._parse_profile(options.get("profile"), seed)
        delay = options.get("release_delay_steps", 0)
        if not isinstance(delay, (int, np.integer)) or isinstance(delay, bool) or delay < 0:
            raise ConfigError(f"options.release_delay_steps must be an integer >= 0, got {delay!r}")
        event = self._parse_event(options.get("event"), object_name)
        if object_name != self.object_name:
            self._load(object_name)
        jitter = self.np_random.uniform(-1.0, 1.0, size=2) * self.config.start_jitter_m
        release = int(delay) * self.config.control_dt_s + float(self.np_random.uniform(0.0, self.config.release_jitter_s))
        phase = self.np_random.uniform(0.0, 2 * math.pi, size=2)
        self._reset_state(lane, lane_y, profile, event, release, jitter, phase)
        return self._observe(), self._info()

    def _lane_y(self, lane: Any) -> float:
        """Across-belt start position [m] of the ``lane`` option: a lane letter's centre line
        (``world.lanes``), or a position in metres between the outer lanes, given as a number or
        as its decimal string (the ``lane`` label trials.csv holds for it, e.g. ``"0.158"``)."""
        lanes = self.config.lanes
        if lane in lanes:
            return float(lanes[lane])
        try:
            y = float(lane) if not isinstance(lane, bool) else math.nan
        except (TypeError, ValueError):
            y = math.nan
        low, high = min(lanes.values()), max(lanes.values())
        if not low <= y <= high:
            raise ConfigError(
                f"options.lane: {lane!r} is neither a lane {list(LANES)} nor a position in metres within [{low:g}, {high:g}]"
            )
        return y

    def _parse_profile(self, value: Any, seed: int | None) -> BeltProfile:
        cfg = self.config
        if value is None:
            value = cfg.default_condition
        if isinstance(value, BeltProfile):
            return value
        if isinstance(value, str):
            return BeltProfile.from_condition(
                value,
                0 if seed is None else seed,
                rpm_range=cfg.rpm_range,
                rpm_limits=cfg.rpm_limits,
                segment_s=cfg.random_segment_s,
                step_before_arrival_s=cfg.step_before_arrival_s,
            )
        if isinstance(value, dict):
            return BeltProfile.from_dict(value)
        raise ConfigError(f"options.profile must be a BeltProfile, a condition name or a mapping, got {value!r}")

    def _parse_event(self, event: Any, object_name: str) -> dict[str, Any] | None:
        if event is None:
            return None
        if not isinstance(event, dict) or event.get("kind") not in EVENT_KINDS:
            kind = event.get("kind") if isinstance(event, dict) else event
            raise ConfigError(f"options.event.kind: unknown event {kind!r}; allowed: {list(EVENT_KINDS)} or None")
        ev = dict(event)
        allowed = {"push": {"kind", "time_s", "to_lane"}, "relocate": {"kind", "time_s", "x_m"}, "roll": {"kind", "speed_m_s"}}
        unknown = sorted(set(ev) - allowed[ev["kind"]])
        if unknown:
            raise ConfigError(f"options.event: unknown key(s) {unknown} for {ev['kind']}; allowed: {sorted(allowed[ev['kind']])}")
        if ev["kind"] in ("push", "relocate"):
            t = ev.get("time_s")
            if not isinstance(t, (int, float)) or t <= 0:
                raise ConfigError(f"options.event.time_s must be a positive number (s), got {t!r}")
        if ev["kind"] == "push" and ev.get("to_lane") not in LANES:
            raise ConfigError(f"options.event.to_lane: unknown lane {ev.get('to_lane')!r}; allowed: {list(LANES)}")
        if ev["kind"] == "relocate":
            x = ev.setdefault("x_m", self.config.object_start_x_m)
            if not isinstance(x, (int, float)) or not -0.55 <= x < self.config.reach_x_m:
                raise ConfigError(f"options.event.x_m must be upstream on the belt (-0.55 <= x < {self.config.reach_x_m}), got {x!r}")
        if ev["kind"] == "roll":
            if object_name not in ROLLING_OBJECTS:
                raise ConfigError(f"options.event roll needs a rolling object {list(ROLLING_OBJECTS)}, got {object_name!r}")
            v = ev.setdefault("speed_m_s", self.config.roll_speed_m_s)
            if not isinstance(v, (int, float)) or v <= 0:
                raise ConfigError(f"options.event.speed_m_s must be > 0, got {v!r}")
        return ev

    def _reset_state(self, lane, lane_y, profile, event, release_s, jitter=(0.0, 0.0), phase=(0.0, 0.0)) -> None:
        cfg, m, d = self.config, self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, self._key)
        self.lane = lane
        self.lane_y = lane_y
        start = np.array([cfg.object_start_x_m + jitter[0], self.lane_y + jitter[1], self.object_spec.rest_height + 0.0005])
        d.qpos[self._obj_q : self._obj_q + 3] = start
        d.qpos[self._obj_q + 3 : self._obj_q + 7] = (1, 0, 0, 0)
        d.mocap_pos[0] = start
        d.mocap_quat[0] = (1, 0, 0, 0)
        d.eq_active[self._hold] = 1
        self.release_s = float(release_s)
        self.profile = profile.resolved(self.release_s, cfg.reach_x_m - start[0], cfg.roller_radius_m)
        self.event = event
        self._event_state: dict[str, Any] = {}
        self._phase = np.asarray(phase, dtype=float)
        self._released = False
        self._belt_travel = 0.0
        self._steps = 0
        self._history: deque[bool] = deque(maxlen=self._window)
        self._wobbles = self.object_spec.wobble_m > 0
        self.belt_rpm = self._belt_speed = math.nan  # the first _set_belt always writes
        self._set_belt(0.0)
        mujoco.mj_forward(m, d)
        self._last_command = self.robot.read_joints()
        self._last_command[:] = d.ctrl[:5]

    def step(self, action):
        sent = self.robot.send(np.asarray(action, dtype=np.float32))
        self._last_command = sent
        m, d, cfg = self.model, self.data, self.config
        nstep, chunk_dt, update, mj_step = cfg.substeps_per_update, self._chunk_dt, self._update, mujoco.mj_step
        for _ in range(self._n_updates):
            update(chunk_dt)
            mj_step(m, d, nstep=nstep)
        self._steps += 1
        info = self._info()
        ok = bool(info["object_between_fingers"] and info["object_height"] >= cfg.success_height_m)
        self._history.append(ok)
        info["is_success"] = len(self._history) == self._window and all(self._history)
        truncated = self._steps >= cfg.episode_steps
        return self._observe(), float(ok), False, truncated, info

    def render(self):
        if self.render_mode is None:
            return None
        return self._render(self.config.camera, self.config.image_height, self.config.image_width)

    def render_view(self, camera: str = "scene", height: int = 480, width: int = 960) -> np.ndarray:
        """A frame from any scene camera at any size (figures); not the observation."""
        return self._render(camera, height, width)

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    # --- physics helpers ---------------------------------------------------------------
    def _set_belt(self, t: float) -> None:
        rpm = self.profile.rpm_at(t)
        if rpm != self.belt_rpm:
            self.belt_rpm = rpm
            self._belt_speed = self.config.belt_speed(rpm)
        self._belt_vel[0] = self._belt_speed

    def _update(self, dt: float) -> None:
        d = self.data
        t = d.time
        self._set_belt(t)
        if not self._released and t >= self.release_s:
            self._released = True
            d.eq_active[self._hold] = 0
            if self.event and self.event["kind"] == "roll":
                self._launch_ball()
        if self._released:
            self._belt_travel += self._belt_speed * dt
        self._obj_xfrc[:] = 0
        ev = self.event
        if ev is None and not self._wobbles:
            return
        cfg = self.config
        if ev is not None and self._released:
            if ev["kind"] == "push" and t >= ev["time_s"]:
                self._push(cfg.lanes[ev["to_lane"]])
            elif ev["kind"] == "relocate" and t >= ev["time_s"]:
                self._relocate(t, ev["x_m"])
        if self._wobbles and self._released:
            self._wobble(t)

    def _contacts(self) -> tuple[bool, bool]:
        """(object touches the belt, object touches a pad)."""
        d = self.data
        on_belt = touch = False
        if d.ncon:
            mine, belt, pads = self._obj_geoms, self._belt, self._pads
            for g1, g2 in d.contact.geom[: d.ncon].tolist():  # Python ints: set lookups without numpy scalars
                if g1 in mine or g2 in mine:
                    other = g2 if g1 in mine else g1
                    on_belt |= other == belt
                    touch |= other in pads
        return on_belt, touch

    def _push(self, target_y: float) -> None:
        """Lane change with a reaching tool: a force at the object's base, speed-capped."""
        d, cfg, spec = self.data, self.config, self.object_spec
        st = self._event_state
        if st.get("done"):
            return
        pos = d.qpos[self._obj_q : self._obj_q + 3]
        vy = d.qvel[self._obj_v + 1]
        err = target_y - pos[1]
        if abs(err) < 0.002 and abs(vy) < 0.02:
            st["done"] = True
            return
        v_des = float(np.clip(6.0 * err, -cfg.push_speed_m_s, cfg.push_speed_m_s))
        f = float(np.clip(spec.mass * 60.0 * (v_des - vy) + math.copysign(spec.mass * 9.81, v_des), -cfg.push_force_n, cfg.push_force_n))
        com = d.xipos[self._obj_body]
        base = np.array([pos[0], pos[1], 0.003])
        force = np.array([0.0, f, 0.0])
        d.xfrc_applied[self._obj_body, :3] = force
        d.xfrc_applied[self._obj_body, 3:] = np.cross(base - com, force)

    def _relocate(self, t: float, x_back: float) -> None:
        """Take the object off the belt and put it back upstream (a hand carrying it)."""
        d, cfg = self.data, self.config
        st = self._event_state
        if st.get("done"):
            return
        if "path" not in st:
            p0 = d.qpos[self._obj_q : self._obj_q + 3].copy()
            d.mocap_pos[0] = p0
            d.mocap_quat[0] = d.qpos[self._obj_q + 3 : self._obj_q + 7]
            up = p0 + (0, 0, cfg.carry_height_m)
            back = np.array([x_back, p0[1], up[2]])
            down = np.array([x_back, p0[1], self.object_spec.rest_height + 0.002])
            pts = [p0, up, back, down]
            times = [t]
            for a, b in zip(pts, pts[1:]):
                times.append(times[-1] + float(np.linalg.norm(b - a)) / cfg.carry_speed_m_s)
            st["path"] = (np.array(times), np.array(pts))
            d.eq_active[self._hold] = 1
        times, pts = st["path"]
        if t >= times[-1]:
            d.eq_active[self._hold] = 0
            st["done"] = True
            return
        d.mocap_pos[0] = [np.interp(t, times, pts[:, k]) for k in range(3)]

    def _launch_ball(self) -> None:
        d = self.data
        v = float(self.event["speed_m_s"])
        r = self.object_spec.size[0]
        vx = self.config.belt_speed(self.belt_rpm)
        d.qvel[self._obj_v : self._obj_v + 3] = (vx, v, 0.0)
        # rolling without slip across the belt: spin about -x for +y motion
        d.qvel[self._obj_v + 3 : self._obj_v + 6] = (-v / r, 0.0, 0.0)

    def _wobble(self, t: float) -> None:
        """The apple's irregular path: it sways side to side and back and forth as it rides."""
        d, spec = self.data, self.object_spec
        on_belt, touch = self._contacts()
        if not on_belt or touch:
            return
        w = 2 * math.pi / spec.wobble_period_s
        tr = t - self.release_s
        y_ref = self.lane_y + spec.wobble_m * math.sin(w * tr + self._phase[0])
        vy_ref = spec.wobble_m * w * math.cos(w * tr + self._phase[0])
        x_ref = self.config.object_start_x_m + self._belt_travel + 0.5 * spec.wobble_m * math.sin(0.7 * w * tr + self._phase[1])
        pos = d.qpos[self._obj_q : self._obj_q + 3]
        vel = d.qvel[self._obj_v : self._obj_v + 3]
        k, c = 40.0, 12.0
        fy = spec.mass * (k * (y_ref - pos[1]) + c * (vy_ref - vel[1]))
        fx = spec.mass * k * (x_ref - pos[0])
        d.xfrc_applied[self._obj_body, :2] = np.clip((fx, fy), -1.0, 1.0)

    # --- observations ----------------------------------------------------------------
    def _render(self, camera: str, height: int, width: int) -> np.ndarray:
        r = self._renderer(height, width)
        r.update_scene(self.data, camera)
        return r.render()

    def _observe(self) -> dict[str, np.ndarray]:
        return {
            "image": self._render(self.config.camera, self.config.image_height, self.config.image_width),
            "joints": self.robot.read_joints(),
        }

    def _info(self) -> dict[str, Any]:
        d, cfg, spec = self.data, self.config, self.object_spec
        pos = d.qpos[self._obj_q : self._obj_q + 3].copy()
        vel = d.qvel[self._obj_v : self._obj_v + 3].copy()
        site_xpos = d.site_xpos
        ee = site_xpos[self._ee].copy()
        pads = site_xpos[self._pad_sites[0]] - site_xpos[self._pad_sites[1]]
        gap = math.sqrt(pads.dot(pads))  # np.linalg.norm's own sum and root
        rot = d.site_xmat[self._ee].reshape(3, 3)
        centre = pos if spec.shape == "apple" else d.xipos[self._obj_body]
        lx, ly, lz = (rot.T @ (centre - ee)).tolist()
        between = abs(ly) < gap / 2 and abs(lx) < _PAD_HALF[0] + 0.012 and abs(lz) < _PAD_HALF[1] + 0.012
        on_belt, _ = self._contacts()
        height = float(pos[2] - spec.rest_height)
        tipped = False
        if spec.upright and not between:
            z_axis = d.xmat[self._obj_body].reshape(3, 3)[:, 2]
            tipped = bool(z_axis[2] < math.cos(math.radians(cfg.tipped_angle_deg)))
        return {
            "is_success": len(self._history) == self._window and all(self._history),
            "time": float(round(d.time, 9)),
            "belt_rpm": float(self.belt_rpm),
            "object_pos": pos,
            "object_vel": vel,
            "ee_pos": ee,
            "gripper_opening": gap,
            "object_between_fingers": between,
            "object_height": height,
            "object_tipped": tipped,
            "object_on_belt": bool(on_belt),
            "lane_y": self.lane_y,
            "released": self._released,
        }
