"""The paper's names and shared facts, defined once: what trials, configs, models and reports share.

Every package imports these from here. This module imports only the standard library, so the data,
robot and analysis packages can use the names without loading MuJoCo, Gymnasium or
torch (``movgrasp/world/__init__.py`` imports the first two).
"""

from __future__ import annotations

import re
from typing import Sequence

#: Camera frame (rows, columns, RGB channels): the paper's 64x128 images (Sec. IV-A), read by the
#: twin's camera, the hardware camera, the raw-log format and the models.
IMAGE_SHAPE: tuple[int, int, int] = (64, 128, 3)
#: A pixel belongs to the red taught object when its red channel exceeds its green one by this much
#: (uint8 units): the object mask of the attention figures and of the ``centroid`` image encoder.
RED_MARGIN = 60
#: A frame shows the object when at least this many of its pixels are red.
MIN_OBJECT_PIXELS = 8
#: Lanes across the belt (paper Fig. 3(b)), A nearest the robot; the index is part of the trial seed
#: (:func:`movgrasp.rollout.grid.trial_seed`: never reorder).
LANES: tuple[str, ...] = ("A", "B", "C", "D", "E")
#: Lanes taught by demonstration (paper section IV-B); the others are untaught.
TAUGHT_LANES: tuple[str, ...] = ("A", "C", "E")
#: Belt conditions of Table I, in the paper's column order; the index is part of the trial seed.
CONDITIONS: tuple[str, ...] = (
    "fixed-50", "fixed-68", "fixed-75", "fixed-88", "fixed-100", "step-50-100", "step-100-50", "random",
)
#: A roller speed in a condition name: rpm, at most one decimal, written shortest (65, 67.5; not 65.0 or
#: 065), so each speed has one spelling and so one trial seed (:func:`movgrasp.rollout.grid.trial_seed`).
_RPM = r"[1-9][0-9]{0,2}(?:\.[1-9])?"
_CONDITION = re.compile(rf"(fixed)-({_RPM})|(step)-({_RPM})-({_RPM})")


def condition_rpms(name: str) -> tuple[str, tuple[float, ...]] | None:
    """The kind and roller speeds of a belt condition name, or None for a name that is none.

    ``random`` -> ``("random", ())``; ``fixed-<rpm>`` -> ``("fixed", (rpm,))``; ``step-<a>-<b>``
    (``a != b``) -> ``("step", (a, b))``, for any speed (:data:`CONDITIONS` are such names). Whether a
    speed lies in the belt's range is the caller's check (``world.rpm_limits``).
    """
    if name == "random":
        return "random", ()
    match = _CONDITION.fullmatch(name) if isinstance(name, str) else None
    if match is None:
        return None
    if match.group(1):
        return "fixed", (float(match.group(2)),)
    rpms = (float(match.group(4)), float(match.group(5)))
    return ("step", rpms) if rpms[0] != rpms[1] else None


def condition_group(condition: str) -> str:
    """``fixed``, ``step`` or ``random``: the column groups of Table I."""
    return condition.split("-", 1)[0]


#: A start position across the belt is given to a tenth of a millimetre (4 decimals, in metres): the
#: ``lane`` label of trials.csv (:func:`position_label`) and its trial seed code
#: (:func:`movgrasp.rollout.grid.trial_seed`).
POSITION_DECIMALS = 4
#: A start position within this distance [m] of a taught lane's centre line counts as taught: about the
#: hand-placement scatter of the demonstrations about their lane (``world.start_jitter_m``).
TAUGHT_TOLERANCE_M = 0.005


def positions_of(lane: str, taught_lanes: Sequence[str], taught_y: Sequence[float]) -> str:
    """``taught`` or ``untaught`` for ``lane`` (paper: taught A, C, E).

    A lane letter is taught when it is one of ``taught_lanes``; a position in metres (its label,
    e.g. ``"0.158"``) when it lies within :data:`TAUGHT_TOLERANCE_M` of one of ``taught_y``, the
    taught lanes' centre lines.
    """
    if lane in LANES:
        return "taught" if lane in taught_lanes else "untaught"
    y = float(lane)
    return "taught" if any(abs(y - t) <= TAUGHT_TOLERANCE_M + 1e-12 for t in taught_y) else "untaught"


def position_label(value: float) -> str:
    """The ``lane`` label of a start position in metres (``0.158`` -> ``"0.158"``), as trials.csv holds it."""
    return f"{float(value):.{POSITION_DECIMALS}f}".rstrip("0").rstrip(".")


#: Evaluation tasks (paper section V), in report order; the index is part of the trial seed.
TASKS: tuple[str, ...] = ("table1", "disturbance", "untaught-objects", "rolling-ball", "irregular", "generalisation")
#: The ``ceiling`` stage's folder under ``paths.results`` (written by :mod:`movgrasp.ceiling`, read by the
#: report), and the ``method`` and ``model`` of its trials: the twin's ideal ground-truth controller.
CEILING_DIR = "ceiling"
IDEAL = "ideal"
#: Failure labels of a closed-loop trial, as decided by :func:`movgrasp.rollout.labels.label_trial`
#: (the meaning of each is tabled there); a successful trial carries "".
FAILURE_LABELS: tuple[str, ...] = ("early", "late", "no_reach", "dropped", "knocked", "nan_action")
#: Columns of ``trials.csv``, in file order: the trials contract, written by ``evaluate``
#: (:mod:`movgrasp.rollout.evaluation`) and read by ``report`` (:mod:`movgrasp.analysis.trials`).
TRIAL_COLUMNS: tuple[str, ...] = (
    "method", "model", "seed", "task", "condition", "lane", "positions", "object",
    "trial", "trial_seed", "success", "failure", "grasp_time", "episode_time", "backend",
)


def run_name(method: str, model: str, seed: int) -> str:
    """The name of one trained policy, ``<method>-<model>-s<seed>``: its folder under ``models/`` and
    ``results/`` and its key in ``runs`` (params.yaml)."""
    return f"{method}-{model}-s{int(seed)}"
