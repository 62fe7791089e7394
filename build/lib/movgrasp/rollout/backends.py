"""The two backends of an evaluation: the twin's env, reset options and arm facts, and the real arm's."""

from __future__ import annotations

import zlib
from typing import Any, Sequence

import numpy as np

from movgrasp.errors import ConfigError
from movgrasp.rollout.eval_config import EventConfig
from movgrasp.rollout.grid import GridConfig, TrialSpec
from movgrasp.rollout.summaries import ArmFacts


# --------------------------------------------------------------------------- the twin


def check_objects(grid: GridConfig, known: Sequence[str]) -> None:
    """Every object of the catalogue must exist in the world."""
    for name in grid.objects:
        if name not in known:
            raise ConfigError(f"eval.objects: unknown object {name!r} (the world has: {', '.join(sorted(known))})")


def make_sim_env(world: Any, episode_steps: int) -> Any:
    """One twin env for ``episode_steps``-step episodes, rendering the training camera.

    Picklable as ``functools.partial(make_sim_env, world)`` (the worker passes the steps).
    """
    import dataclasses

    from movgrasp.world import ConveyorGraspEnv

    return ConveyorGraspEnv(dataclasses.replace(world, episode_steps=int(episode_steps)), render_mode="rgb_array")


def _event_rng(trial: TrialSpec) -> np.random.Generator:
    # A stable integer mix of the trial seed (never Python's hash()).
    return np.random.default_rng([trial.trial_seed, zlib.crc32(b"eval-event")])


def sim_reset_options(trial: TrialSpec, world: Any, events: "EventConfig") -> dict[str, Any]:
    """``env.reset`` options of one trial: lane, seeded belt profile, object, event.

    Disturbances (paper section V-C) happen a seeded time in ``events.lead_s`` before the
    object would reach the robot at the profile's first speed: ``lane_push`` pushes it to
    another lane (seeded), ``take_off_put_back`` lifts it off and puts it back at the
    start position upstream. ``roll`` launches it across the belt (sections V-E, V-F).
    """
    from movgrasp.world import BeltProfile

    profile = BeltProfile.from_condition(
        trial.condition,
        trial.trial_seed,
        rpm_range=tuple(world.rpm_range),
        rpm_limits=tuple(world.rpm_limits),
        segment_s=tuple(world.random_segment_s),
        step_before_arrival_s=tuple(world.step_before_arrival_s),
    )
    event: dict[str, Any] | None = None
    if trial.event in ("lane_push", "take_off_put_back"):
        rng = _event_rng(trial)
        arrival = (world.reach_x_m - world.object_start_x_m) / world.belt_speed(profile.rpms[0])
        time_s = round(max(arrival - float(rng.uniform(*events.lead_s)), world.control_dt_s), 6)
        if trial.event == "lane_push":
            others = [lane for lane in sorted(world.lanes) if lane != trial.lane]
            event = {"kind": "push", "time_s": time_s, "to_lane": others[int(rng.integers(len(others)))]}
        else:
            event = {"kind": "relocate", "time_s": time_s}
    elif trial.event == "roll":
        event = {"kind": "roll"}
    return {"lane": trial.lane, "profile": profile, "object": trial.object, "event": event}


# --------------------------------------------------------------------------- the real arm


def hardware_reset_options(trial: TrialSpec) -> dict[str, Any]:
    """``env.reset`` options of one trial on the real arm (``robot.backend=hardware``).

    What the operator is asked to set up: lane, belt condition (e.g. ``fixed-50``),
    object and event; running the belt and the disturbance is theirs. The task and trial
    index go along for the operator's prompt and judgement.
    """
    return {"lane": trial.lane, "profile": trial.condition, "object": trial.object, "event": trial.event,
            "task": trial.task, "trial": trial.trial}


def hardware_arm_facts(env: Any) -> ArmFacts:
    """The gripper's open and closed ends from the env's (calibrated) action space.

    The operator labels failures on hardware (:func:`summarise_logs`), so the belt
    direction is only nominal: the twin's, along +x.
    """
    from movgrasp.rollout.loop import command_limits

    low, high = command_limits(env)
    return ArmFacts(gripper_open=float(high[4]), gripper_closed=float(low[4]), belt_direction=(1.0, 0.0, 0.0))


def sim_arm_facts(env: Any) -> ArmFacts:
    """The twin's gripper ends and belt direction, read from the env (its MJCF), not repeated.

    The gripper command is the finger travel (pad gap = 0.040 + 2 x, world env docstring):
    the actuator's upper bound is fully open, the lower bound closed past contact. The
    belt direction is that of the belt geom's surface velocity after a reset.
    """
    from movgrasp.rollout.loop import command_limits

    low, high = command_limits(env)
    base = env.unwrapped
    base.reset(seed=0)
    velocity = np.asarray(base.model.geom_surfacevel[base.model.geom("belt").id][:3], dtype=np.float64)
    if not np.linalg.norm(velocity) > 0:
        raise ConfigError(f"{type(base).__name__}: the belt does not move after reset; cannot tell its direction")
    direction = velocity / np.linalg.norm(velocity)
    return ArmFacts(gripper_open=float(high[4]), gripper_closed=float(low[4]),
                    belt_direction=tuple(float(v) for v in direction))


__all__ = [
    "hardware_arm_facts",
    "hardware_reset_options",
    "make_sim_env",
    "sim_arm_facts",
    "sim_reset_options",
]
