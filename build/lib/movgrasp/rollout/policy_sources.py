"""The policies an evaluation runs: the world's ideal controller, or a trained checkpoint's :class:`~movgrasp.models.Policy`."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from movgrasp.errors import ConfigError


class IdealPolicy:
    """The world's ground-truth controller (``movgrasp.teleop.ideal``) behind :class:`PolicyLike`.

    It reads the simulator's state (``observe_info``), never the camera: the ceiling of
    the twin, and a policy for testing the loop before any model is trained.
    """

    def __init__(self, config: Any = None) -> None:
        self.config = config
        self.controllers: list[Any] = []
        self.infos: list[Mapping[str, Any]] = []

    def bind_envs(self, envs: Sequence[Any]) -> None:
        from movgrasp.teleop.ideal import IdealController

        self.controllers = [IdealController.for_env(env, self.config) for env in envs]

    def reset(self, batch_size: int = 1) -> None:
        if len(self.controllers) != batch_size:
            raise ConfigError("IdealPolicy: bind_envs must be called with one env per trial before reset")
        for controller in self.controllers:
            controller.reset()

    def observe_info(self, infos: Sequence[Mapping[str, Any]]) -> None:
        self.infos = list(infos)

    def step(self, image: np.ndarray, joints: np.ndarray) -> np.ndarray:
        batched = np.asarray(joints).ndim == 2
        joints_b = np.asarray(joints).reshape(len(self.controllers), -1)
        images_b = np.asarray(image).reshape(len(self.controllers), *np.asarray(image).shape[-3:])
        out = np.stack([
            c.act({"image": im, "joints": j}, info)
            for c, im, j, info in zip(self.controllers, images_b, joints_b, self.infos)
        ]).astype(np.float32)
        return out if batched else out[0]


def load_policy(path: str) -> Any:
    """The policy of a checkpoint (picklable factory: ``functools.partial(load_policy, path)``)."""
    from movgrasp.models import Policy

    return Policy.from_checkpoint(path)


__all__ = [
    "IdealPolicy",
    "load_policy",
]
