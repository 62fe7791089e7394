"""Ground-truth tracking controller: the ceiling of the twin.

Measures what the world allows before any learned policy is judged: with the object's true position and velocity it

1. hovers above the object's lane upstream of the robot,
2. blends onto the object's predicted position so the gripper meets it with matched velocity,
3. descends while tracking,
4. closes when the object is centred between the fingers,
5. lifts (radially inward at far lanes, where straight up is out of reach) and returns to
   the initial posture holding the object (paper Sec. IV-B: reach, grasp, return).

Each command leads the object by ``lead_s`` beyond the next control step (servo lag), and
the Cartesian target is corrected for the servos' gravity sag (``MujocoRobot.static_sag``).
It is a controller for the sim only (it reads ``info``), never a source of training data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from movgrasp.robot.kinematics import inverse_down

HOME = np.array([0.0, -1.05, 0.35, 0.70])


@dataclass
class IdealConfig:
    hover_height_m: float = 0.05  # hover this far above the grasp point before descending
    meet_x_m: float = -0.03  # along-belt point where the gripper waits for the object
    blend_distance_m: float = 0.06  # blend from hover onto the object over this approach distance
    lead_s: float = 0.0  # velocity lead beyond the next step (the XM430 model settles within a step)
    descend_tol_m: float = 0.010  # start descending once the horizontal error is below this
    descend_step_m: float = 0.03  # max descent per control step
    close_tol_xy_m: float = 0.006  # close when centred within this (horizontal) ...
    close_tol_z_m: float = 0.006  # ... and this (vertical)
    min_grasp_z_m: float = 0.017  # keep the pad bottoms above the belt
    close_steps: int = 4  # keep tracking this many steps while the fingers close
    lift_height_m: float = 0.08  # lift above the grasp point
    lift_inward_m: float = 0.05  # and this far toward the base
    lift_steps: int = 5
    return_steps: int = 12  # joint-space return to the initial posture
    give_up_x_m: float = 0.12  # the object passed the robot: return home
    gripper_open: float = 0.017  # finger travel: 74 mm pad gap (real stroke 20-75 mm)
    gripper_close: float = -0.010  # past contact, for grip force
    control_dt_s: float = 0.1
    sag_correction: bool = True


class IdealController:
    """``act(obs, info) -> action``; use :meth:`for_env` to bind it to an env's robot."""

    def __init__(self, config: IdealConfig | None = None, robot=None, env=None) -> None:
        self.config = config or IdealConfig()
        self.robot = robot
        self._env = env
        self.reset()

    @classmethod
    def for_env(cls, env, config: IdealConfig | None = None) -> "IdealController":
        """Bind to ``env``: its robot (for the gravity-sag model) and its current object."""
        return cls(config, env.unwrapped.robot, env.unwrapped)

    @property
    def grasp_offset(self) -> float:
        return 0.0 if self._env is None else self._env.object_spec.grasp_offset

    def reset(self) -> None:
        self.phase = "approach"
        self._count = 0
        self._track = None
        self._z = None
        self._start_q = None
        self._last_q = HOME.copy()
        self.closed_at: float | None = None

    def _joint_command(self, target: np.ndarray, gripper: float) -> np.ndarray:
        ik = inverse_down(target)
        q = ik.q.copy()
        if self.config.sag_correction and self.robot is not None:
            q = q + self.robot.static_sag(q)
        self._last_q = q
        return np.append(q, gripper).astype(np.float32)

    def act(self, obs: dict, info: dict) -> np.ndarray:
        c = self.config
        p = np.asarray(info["object_pos"], dtype=float)
        v = np.asarray(info["object_vel"], dtype=float)
        ee = np.asarray(info["ee_pos"], dtype=float)
        if self._env is not None:
            self.robot = self._env.robot  # the env swaps models when the object changes
        grasp_z = max(p[2] + self.grasp_offset, c.min_grasp_z_m)
        pred = p + v * (c.control_dt_s + c.lead_s)
        pred[2] = grasp_z

        if self.phase in ("approach", "track"):
            if p[0] > c.give_up_x_m:
                self.phase = "return"
                self._start_q = self._last_q.copy()
                self._count = 0
            else:
                hover = np.array([c.meet_x_m, p[1] + v[1] * (c.control_dt_s + c.lead_s), grasp_z + c.hover_height_m])
                w = (pred[0] - (c.meet_x_m - c.blend_distance_m)) / c.blend_distance_m
                w = float(np.clip(w, 0.0, 1.0))
                w = w * w * (3 - 2 * w)
                xy = (1 - w) * hover[:2] + w * pred[:2]
                err_xy = float(np.linalg.norm(ee[:2] - p[:2]))
                if self._z is None:
                    self._z = hover[2]
                if w >= 1.0 and err_xy < c.descend_tol_m:
                    self.phase = "track"
                if self.phase == "track":
                    self._z = max(grasp_z, self._z - c.descend_step_m)
                else:
                    self._z = hover[2]
                target = np.array([xy[0], xy[1], self._z])
                if self.phase == "track" and err_xy < c.close_tol_xy_m and abs(ee[2] - grasp_z) < c.close_tol_z_m:
                    self.phase = "close"
                    self._count = 0
                    self.closed_at = float(info["time"])
                return self._joint_command(target, c.gripper_open if self.phase != "close" else c.gripper_close)

        if self.phase == "close":
            self._count += 1
            self._track = np.array([pred[0], pred[1], grasp_z])
            if self._count >= c.close_steps:
                self.phase = "lift"
                self._count = 0
                self._lift_from = self._track.copy()
            return self._joint_command(self._track, c.gripper_close)

        if self.phase == "lift":
            self._count += 1
            s = min(1.0, self._count / c.lift_steps)
            start = self._lift_from
            r = math.hypot(start[0], start[1])
            inward = start[:2] * (max(r - c.lift_inward_m * s, 0.08) / r)
            target = np.array([inward[0], inward[1], start[2] + c.lift_height_m * s])
            if self._count >= c.lift_steps:
                self.phase = "return"
                self._count = 0
                self._start_q = self._last_q.copy()
            return self._joint_command(target, c.gripper_close)

        # return / home
        gripper = c.gripper_close if self.closed_at is not None else c.gripper_open
        self._count += 1
        s = min(1.0, self._count / c.return_steps)
        s = s * s * (3 - 2 * s)
        q = (1 - s) * self._start_q + s * HOME
        return np.append(q, gripper).astype(np.float32)


def run_ideal_episode(env, lane: str, condition: str, seed: int, object_name: str = "red_cylinder",
                      config: IdealConfig | None = None) -> bool:
    """One episode of the ideal controller; True when ``info["is_success"]`` at the end."""
    obs, info = env.reset(seed=seed, options={"lane": lane, "profile": condition, "object": object_name})
    ctl = IdealController.for_env(env, config)
    truncated = False
    while not truncated:
        obs, _, _, truncated, info = env.step(ctl.act(obs, info))
    return bool(info["is_success"])


def ceiling_table(env, conditions, lanes, trials: int, seed_base: int = 100000) -> dict[tuple[str, str], int]:
    """Successes of the ideal controller per (condition, lane) over ``trials`` seeded trials.

    Trial ``k`` of every cell uses seed ``seed_base + k`` (evaluation range)."""
    return {
        (cond, lane): sum(run_ideal_episode(env, lane, cond, seed_base + k) for k in range(trials))
        for cond in conditions
        for lane in lanes
    }


def main(argv: list[str] | None = None) -> None:
    """``python -m movgrasp.teleop.ideal --trials 20``: print the ceiling table (markdown)."""
    import argparse

    from movgrasp.vocabulary import CONDITIONS, LANES
    from movgrasp.world import ConveyorGraspEnv

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--conditions", nargs="*", default=list(CONDITIONS))
    parser.add_argument("--lanes", nargs="*", default=list(LANES))
    args = parser.parse_args(argv)
    env = ConveyorGraspEnv()
    table = ceiling_table(env, args.conditions, args.lanes, args.trials)
    print("| condition | " + " | ".join(args.lanes) + " |")
    print("|---|" + "---|" * len(args.lanes))
    for cond in args.conditions:
        print(f"| {cond} | " + " | ".join(f"{table[(cond, lane)]}/{args.trials}" for lane in args.lanes) + " |")


if __name__ == "__main__":
    main()
