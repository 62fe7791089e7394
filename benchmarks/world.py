"""The twin's own costs: one camera frame, 14 s of physics, one closed-loop episode.

``render_ms``          one 64x128 RGB frame of the training camera (``env.render()``:
                       ``update_scene`` + offscreen render + read-back)
``physics_episode_s``  the physics of one 140-step (14 s) episode alone: the same loop as
                       :meth:`ConveyorGraspEnv.step` (command, belt/event updates every
                       ``substeps_per_update`` steps, ``mj_step``) without the frame and the
                       ``info`` dict, replaying a teaching log's commands (grasp, lift and all)
``episode_s``          one closed-loop episode through :func:`movgrasp.rollout.loop.run_trial`
                       (reset, 140 x (policy step, clip, env step with its frame and info), the
                       recorder), with the lstm policy on one torch thread
``episode_floor_s``    physics + (steps + 1) frames (the reset renders one) + steps policy steps,
                       each measured separately; ``episode_over_floor`` = episode_s / floor
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import mujoco
import numpy as np

from benchmarks import repeat, summarize
from movgrasp.vocabulary import CONDITIONS, LANES
from movgrasp.rollout.loop import LoopConfig, run_trial
from movgrasp.world import BeltProfile, ConveyorGraspEnv, WorldConfig

#: Seeds of the benchmark's closed-loop trials (inside the evaluation range, as the grid's).
EPISODE_SEED = 100000


def make_env(world: WorldConfig, steps: int | None = None) -> ConveyorGraspEnv:
    if steps is not None:
        world = dataclasses.replace(world, episode_steps=int(steps))
    return ConveyorGraspEnv(world, render_mode="rgb_array")


def trial_options(i: int) -> dict[str, Any]:
    """Trial ``i`` of the benchmark: lanes and Table I conditions cycled, seeded profile."""
    return {"lane": LANES[i % len(LANES)], "profile": CONDITIONS[i % len(CONDITIONS)], "object": "red_cylinder"}


def bench_render(env: ConveyorGraspEnv, frames: int, warmup: int = 5) -> dict[str, Any]:
    """``render_ms``: one training-camera frame, ``frames`` times after ``warmup``."""
    env.reset(seed=EPISODE_SEED, options={"lane": "C", "profile": "fixed-50"})
    return summarize(repeat(env.render, frames, warmup=warmup, scale=1e3))


def physics_episode(env: ConveyorGraspEnv, commands: np.ndarray, seed: int = EPISODE_SEED) -> float:
    """Seconds of physics for one episode replaying ``commands`` [T, 5] (reset not timed)."""
    import time

    env.reset(seed=seed, options={"lane": "C", "profile": BeltProfile.fixed(50.0)})
    cfg, m, d = env.config, env.model, env.data
    n_updates = cfg.control_substeps // cfg.substeps_per_update
    chunk = cfg.substeps_per_update * cfg.physics_dt_s
    start = time.perf_counter()
    for command in commands:
        env.robot.send(command)
        for _ in range(n_updates):
            env._update(chunk)  # belt speed, release, events: part of the physics of a step
            mujoco.mj_step(m, d, nstep=cfg.substeps_per_update)
    return time.perf_counter() - start


def bench_physics(env: ConveyorGraspEnv, commands: np.ndarray, repeats: int) -> dict[str, Any]:
    """``physics_episode_s`` over ``repeats`` replays (one untimed warm-up)."""
    physics_episode(env, commands)
    return summarize([physics_episode(env, commands) for _ in range(repeats)])


def bench_episode(env: ConveyorGraspEnv, policy: Any, repeats: int, steps: int, loop: LoopConfig) -> dict[str, Any]:
    """``episode_s``: closed-loop trials through ``run_trial`` (one untimed warm-up)."""
    import time

    run_trial(env, policy, EPISODE_SEED, trial_options(0), steps, loop)
    times = []
    for i in range(repeats):
        start = time.perf_counter()
        run_trial(env, policy, EPISODE_SEED + i, trial_options(i), steps, loop)
        times.append(time.perf_counter() - start)
    return summarize(times)


def episode_floor(physics_s: float, render_ms: float, policy_step_ms: float, steps: int) -> float:
    """Seconds an episode cannot go below: its physics, its frames and its policy steps."""
    return physics_s + (steps + 1) * render_ms / 1e3 + steps * policy_step_ms / 1e3


def hold_commands(env: ConveyorGraspEnv, steps: int) -> np.ndarray:
    """Commands that hold the start posture (when no teaching log is at hand)."""
    env.reset(seed=EPISODE_SEED)
    return np.repeat(env.robot.read_joints()[None].astype(np.float32), steps, axis=0)


__all__: Sequence[str] = [
    "bench_episode", "bench_physics", "bench_render", "episode_floor", "hold_commands", "make_env",
    "physics_episode", "trial_options",
]
