"""Choosing a run's checkpoint among its saved epochs by closed-loop validation.

Validation loss is no guide to closed-loop success here (``reports/ablations.md``): the
teacher-forced loss keeps falling while the policy's own rollouts get worse, and seeds
peak at different epochs. The ``validate`` stage therefore runs every candidate
checkpoint of a run on validation trials (trial seeds apart from Table I's) and keeps
the one that grasps most as ``validated.ckpt``, a byte copy, which the ``evaluate``
stage then loads. Candidates, in order: ``best`` (the lowest validation loss, the
paper's choice), the saved epochs from ``from_fraction`` of training on, and ``last``.
Ties go to the earlier candidate, so ``best`` wins unless a rollout beats it.

A chunked run (``chunk`` > 1) then runs its chosen checkpoint at the other run-time
``chunk_decay`` values of ``validation.chunk_decays`` on the same trials (the weights of its
overlapping predictions act at run time only, ``reports/ablations.md``, twenty-second study);
the trained value is the first of these candidates, so it stays unless another value grasps
more. ``validated.ckpt`` is the chosen checkpoint with the chosen value in its model config.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd

from movgrasp.errors import CheckpointError
from movgrasp.io import atomic_path, write_csv
from movgrasp.models.checkpoint import SNAPSHOT_DIR, checkpoint_file, load_checkpoint, snapshot_epochs

CANDIDATE_COLUMNS = ("checkpoint", "chunk_decay", "epochs", "successes", "trials", "chosen")


def candidate_checkpoints(run_dir: str | Path, from_fraction: float) -> list[str]:
    """``best``, the saved epochs at or after ``from_fraction`` of the run's epochs, then ``last``."""
    run_dir = Path(run_dir)
    for name in ("best", "last"):
        if not checkpoint_file(run_dir, name).is_file():
            raise CheckpointError(f"{checkpoint_file(run_dir, name)}: missing; run the train stage first")
    total = load_checkpoint(run_dir / "last.ckpt").epoch + 1
    saved = sorted(n for n in (p.stem for p in (run_dir / SNAPSHOT_DIR).glob("epoch-*.ckpt")) if snapshot_epochs(n) is not None)
    middle = [n for n in saved if from_fraction * total <= snapshot_epochs(n) < total]
    return ["best", *sorted(middle, key=snapshot_epochs), "last"]


def checkpoint_epochs(run_dir: str | Path, name: str) -> int:
    """Epochs of training behind checkpoint ``name`` of ``run_dir``."""
    epochs = snapshot_epochs(name)
    return epochs if epochs is not None else load_checkpoint(checkpoint_file(run_dir, name)).epoch + 1


def choose(scores: pd.DataFrame, among: list[int] | None = None) -> pd.DataFrame:
    """``scores`` (columns of :data:`CANDIDATE_COLUMNS` but ``chosen``; candidate order) with ``chosen`` marked.

    The most successful of the rows ``among`` (positions; every row by default) is chosen, the
    first of ties.
    """
    if scores.empty:
        raise CheckpointError("no candidate checkpoints to choose among")
    scores = scores.reset_index(drop=True).copy()
    among = list(range(len(scores))) if among is None else list(among)
    successes = scores["successes"].to_numpy()[among]
    scores["chosen"] = False
    scores.loc[among[int(successes.argmax())], "chosen"] = True  # argmax: the first of ties
    return scores[list(CANDIDATE_COLUMNS)]


def candidate_folder(checkpoint: str, decay: float, trained_decay: float) -> str:
    """The folder of one candidate's evaluation: the checkpoint's name, with ``-decay<d>`` at another run-time value."""
    return checkpoint if decay == trained_decay else f"{checkpoint}-decay{decay:g}"


def write_choice(run_dir: str | Path, scores: pd.DataFrame, table: str | Path, source: str | Path | None = None) -> str:
    """Copy the chosen checkpoint (or ``source``, its copy at the chosen run-time values) to
    ``<run_dir>/validated.ckpt`` and write ``scores`` to ``table``; the chosen checkpoint's name."""
    name = str(scores.loc[scores["chosen"], "checkpoint"].iloc[0])
    with atomic_path(checkpoint_file(run_dir, "validated")) as tmp:
        shutil.copyfile(source if source is not None else checkpoint_file(run_dir, name), tmp)
    write_csv(table, scores)
    return name


__all__ = ["CANDIDATE_COLUMNS", "candidate_checkpoints", "candidate_folder", "checkpoint_epochs", "choose", "write_choice"]
