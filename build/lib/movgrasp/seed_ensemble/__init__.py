"""Several trained runs of one method and model stepped together as one policy (a seed ensemble).

Every member (a checkpoint of the same method and model kind, typically one per training seed)
sees the same frame and measured joints and keeps its own state, frame history and action
chunks, exactly as it would alone. The command sent is the mean of the members' joint commands.
When every member switches its gripper with hysteresis (``gripper.mode: hysteresis``) the gripper
is closed while more than half of the members' own decisions are closed, and the most open of the
open members' commands is sent otherwise; with continuous grippers the gripper command is the
mean as well (measured in reports/ablations.md, twentieth study).

The ensemble runs the evaluation's own code (:func:`movgrasp.rollout.evaluation.evaluate_policy`
with :class:`EnsemblePolicy` as the policy factory), so its ``trials.csv`` has the same trial seeds
as every member's, with ``seed`` :data:`ENSEMBLE_SEED`.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from movgrasp.errors import CheckpointError, ConfigError

ENSEMBLE_SEED = -1  # the ``seed`` column of an ensemble's trials: negative, so no training seed (the report reads it so)
ENSEMBLE_PARTS = ("validation", "table1")  # the ensemble stage's two evaluations, in the order they run


def combine(commands: np.ndarray, closed: np.ndarray | None) -> np.ndarray:
    """The ensemble's command from the members' real-unit commands ``[M, (B,) J]``.

    ``closed`` None: the mean of every entry. Otherwise the members' gripper decisions ``[M, (B,)]``
    (True = closed): the arm's entries are the mean; the gripper's is a closed member's command
    where more than half of the members are closed (a tie stays open), an open member's elsewhere.
    """
    commands = np.asarray(commands, dtype=np.float32)
    out = commands.mean(axis=0, dtype=np.float32)
    if closed is not None:
        closed = np.asarray(closed, dtype=bool)
        majority = 2 * closed.sum(axis=0) > closed.shape[0]
        grip = commands[..., -1]
        shut = np.where(closed, grip, np.inf).min(axis=0)  # every member's closed value is its bound
        opened = np.where(closed, -np.inf, grip).max(axis=0)
        out[..., -1] = np.where(majority, shut, opened)
    return out


def _identity(policy: Any) -> dict[str, Any]:
    """What every member must share: the model kind, the method, the camera, the joints and the action space."""
    return {"model": policy.name, "method": policy.method, "image_shape": tuple(policy.image_shape),
            "joint_dim": policy.joint_dim, "action_space": policy.checkpoint.model_config.action_space}


class EnsemblePolicy:
    """Several checkpoints of one method and model kind stepped together (see the module docstring)."""

    def __init__(self, checkpoints: Sequence[str | Path]) -> None:
        from movgrasp.models import Policy

        if len(checkpoints) < 2:
            raise ConfigError(f"an ensemble needs at least two members, got {len(checkpoints)}")
        for path in checkpoints:
            if not Path(path).is_file():
                raise CheckpointError(f"{path}: checkpoint not found (an ensemble member; run its 'validate' stage first)")
        self.members = [Policy.from_checkpoint(p) for p in checkpoints]
        first = _identity(self.members[0])
        for path, m in zip(checkpoints, self.members):
            for key, got in _identity(m).items():
                if got != first[key]:
                    raise CheckpointError(f"{path}: {key} {got!r}, the first member's is {first[key]!r}")
        self._vote = all(m.checkpoint.model_config.gripper.mode == "hysteresis" for m in self.members)
        self._shut = [np.float32(m.checkpoint.normalizer.lower[-1]) for m in self.members]

    name = property(lambda self: self.members[0].name)
    method = property(lambda self: self.members[0].method)
    image_shape = property(lambda self: self.members[0].image_shape)
    joint_dim = property(lambda self: self.members[0].joint_dim)

    def reset(self, batch_size: int = 1) -> None:
        for m in self.members:
            m.reset(batch_size)

    def step(self, image: np.ndarray, joints: np.ndarray) -> np.ndarray:
        commands = np.stack([m.step(image, joints) for m in self.members])  # [M, (B,) J]
        closed = None
        if self._vote:  # a hysteresis member sends exactly its closed value while closed
            closed = np.stack([c[..., -1] == shut for c, shut in zip(commands, self._shut)])
        return combine(commands, closed)


def _sha256(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def evaluate_ensemble(checkpoints: Sequence[str | Path], out_dir: str | Path, cfg: Any, world: Any,
                      progress: Callable[[int], None] | None = None) -> Any:
    """Run ``cfg``'s trials (an :class:`~movgrasp.rollout.eval_config.EvalConfig`) with the ensemble of ``checkpoints``.

    Writes ``out_dir`` as the evaluate stage writes a run and returns its
    :class:`~movgrasp.rollout.evaluation.EvalResult`; an interrupted run resumes (the members'
    file hashes are part of the partial results' fingerprint).
    """
    from movgrasp.rollout.eval_config import RunInfo
    from movgrasp.rollout.evaluation import evaluate_policy

    paths = tuple(str(p) for p in checkpoints)
    policy = EnsemblePolicy(paths)  # every member checked before any trial runs
    run = RunInfo(method=policy.method, model=policy.name, seed=ENSEMBLE_SEED)
    del policy
    return evaluate_policy(None, out_dir, cfg, world, run, progress=progress,
                           policy_factory=functools.partial(EnsemblePolicy, paths),
                           fingerprint_extra={"members": [_sha256(Path(p)) for p in paths]})


__all__ = ["ENSEMBLE_PARTS", "ENSEMBLE_SEED", "EnsemblePolicy", "combine", "evaluate_ensemble"]
