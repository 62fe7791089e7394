"""MuJoCo twin of the paper's conveyor-grasp setup (scene, belt profiles, objects, env).

Importing this package registers ``movgrasp/ConveyorGrasp-v0`` with Gymnasium and sets
``MUJOCO_GL=egl`` (headless rendering) unless it is set already: MuJoCo reads it once, when
``mujoco`` is first imported, and every module of ours that imports ``mujoco`` lies in this
package or is imported only from it (``robot.mujoco_robot``, by ``env``), so this is the one
library place that runs early enough, also for ``python -m movgrasp.world.figures`` and for
evaluation workers. The stages set it too, in :func:`movgrasp.stage.run_stage`.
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
if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="movgrasp.world.env:ConveyorGraspEnv")

__all__ = [
    "BeltProfile",
    "ConveyorGraspEnv",
    "ENV_ID",
    "OBJECTS",
    "ObjectSpec",
    "WorldConfig",
]
