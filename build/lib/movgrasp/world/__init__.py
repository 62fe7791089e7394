"""MuJoCo twin of the paper's conveyor-grasp setup (scene, belt profiles, objects, env).

Importing this package sets ``MUJOCO_GL=egl`` (headless rendering) unless it is set already:
MuJoCo reads it once, when ``mujoco`` is first imported, and every module of ours that imports
``mujoco`` lies in this package or is imported only from it (``robot.mujoco_robot``, by
``env``), so this is the one library place that runs early enough, for the stages, for
``python -m movgrasp.teleop.figures`` and for evaluation workers alike.

The Gymnasium id ``movgrasp/ConveyorGrasp-v0`` is registered by :func:`register_env`, not by
the import: ``gymnasium.make(register_env(), ...)``.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as _gym  # noqa: E402

from movgrasp.world.config import WorldConfig  # noqa: E402
from movgrasp.world.env import ConveyorGraspEnv  # noqa: E402
from movgrasp.world.objects import OBJECTS, ObjectSpec  # noqa: E402
from movgrasp.world.profiles import BeltProfile  # noqa: E402

ENV_ID = "movgrasp/ConveyorGrasp-v0"


def register_env() -> str:
    """Register :class:`ConveyorGraspEnv` with Gymnasium as ``ENV_ID`` (once) and return the id."""
    if ENV_ID not in _gym.registry:
        _gym.register(id=ENV_ID, entry_point="movgrasp.world.env:ConveyorGraspEnv")
    return ENV_ID

__all__ = [
    "BeltProfile",
    "ConveyorGraspEnv",
    "ENV_ID",
    "OBJECTS",
    "ObjectSpec",
    "WorldConfig",
    "register_env",
]
