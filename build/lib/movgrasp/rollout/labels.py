"""Failure labels of a closed-loop trial, read from its recorded state (paper Fig. 4).

The paper names two ways the conventional method fails: the gripper closes before the
object has arrived (``early``, Fig. 4(b)) or after it has passed (``late``, Fig. 4(a)).
Its robustness tasks add the arm never moving toward an object it does not recognise
(``no_reach``, section V-F) and grasps that do not hold. Every failed trial here gets one
label, decided in this order:

=============  ==================================================================
``nan_action``  the policy returned a non-finite command; the trial was stopped
``dropped``     the object was held off the belt at some step, but not at the end
``knocked``     the object tipped over while on the belt (it was not held)
``no_reach``    the fingertips never came within ``reach_radius`` of the object
``early``       at the closing that came nearest to the object, the object was
                still upstream of the fingertips by more than ``align_tolerance``
``late``        ... downstream by more than ``align_tolerance`` (it had passed),
                or the arm reached the object but never closed
``dropped``     (also) closed aligned with the object, yet it was never lifted
=============  ==================================================================

"Upstream" is measured along the belt's direction of travel, so the labels hold for
any lane and for objects that change lanes (disturbance task).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from movgrasp.vocabulary import FAILURE_LABELS


@dataclass(frozen=True)
class LabelConfig:
    """Distances that turn a recorded trial into a label (``conf/eval/default.yaml``: ``labels``)."""

    #: Fingertip-object distance [m] under which the arm counts as having reached the object.
    reach_radius: float = 0.05
    #: Along-belt offset [m] at closing within which a close is neither early nor late.
    align_tolerance: float = 0.015
    #: Object height above the belt [m] from which an object between the fingers counts as held.
    lift_height: float = 0.02
    #: Largest joint deviation [rad] (j1..j4) from the start posture that counts as "at home".
    home_tolerance: float = 0.05
    #: Steps at home, after having left it, that count as "returned and waiting" (disturbance task).
    home_wait_steps: int = 10
    #: Joint deviation [rad] from the start posture that counts as having left home.
    leave_distance: float = 0.2


@dataclass(frozen=True)
class TrialOutcome:
    """What :func:`label_trial` reads off one trial."""

    success: bool
    failure: str              # "" on success, else one of FAILURE_LABELS
    grasp_step: int | None    # first step at which the object was held (between fingers, lifted)
    close_step: int | None    # the closing judged (nearest to the object), if any
    along_belt_offset: float | None   # object minus fingertips along the belt at close_step [m]
    min_distance: float | None  # smallest fingertip-object distance over the trial [m]; None: no step ran


def closing_steps(gripper_command: np.ndarray, open_value: float, closed_value: float) -> np.ndarray:
    """Steps at which the gripper command crosses from the open half to the closed half."""
    g = np.asarray(gripper_command, dtype=np.float64)
    mid = 0.5 * (open_value + closed_value)
    closed = (g < mid) if closed_value < open_value else (g > mid)
    was_open = np.concatenate([[True], ~closed[:-1]])
    return np.nonzero(closed & was_open)[0]


def held_mask(between: np.ndarray, height: np.ndarray, cfg: LabelConfig) -> np.ndarray:
    """Steps at which the object is between the fingers and lifted by ``lift_height``."""
    return np.asarray(between, dtype=bool) & (np.asarray(height, dtype=np.float64) > cfg.lift_height)


def label_trial(
    log: Mapping[str, np.ndarray],
    success: bool,
    gripper_open: float,
    gripper_closed: float,
    belt_direction: Sequence[float],
    cfg: LabelConfig = LabelConfig(),
    nan_action: bool = False,
) -> TrialOutcome:
    """Label one trial from its per-step log.

    ``log`` holds, per control step ``t`` (after ``env.step``): ``object_pos`` [T, 3],
    ``ee_pos`` [T, 3], ``object_between_fingers`` [T], ``object_height`` [T],
    ``object_tipped`` [T], ``object_on_belt`` [T] and ``commands`` [T, 5] (the clipped
    command sent at ``t``; entry 4 is the gripper target). ``gripper_open`` and
    ``gripper_closed`` are the gripper command's open and closed ends (the actuator's
    range); ``belt_direction`` the belt's direction of travel in the world frame.
    """
    obj = np.asarray(log["object_pos"], dtype=np.float64)
    ee = np.asarray(log["ee_pos"], dtype=np.float64)
    held = held_mask(log["object_between_fingers"], log["object_height"], cfg)
    grasp_step = int(np.argmax(held)) if held.any() else None
    n = obj.shape[0]
    distance = np.linalg.norm(obj - ee, axis=1) if n else np.zeros(0)
    min_distance = float(distance.min()) if n else None
    closes = closing_steps(np.asarray(log["commands"])[:, 4], gripper_open, gripper_closed) if n else np.zeros(0, int)
    close_step = int(closes[np.argmin(distance[closes])]) if closes.size else None
    direction = np.asarray(belt_direction, dtype=np.float64)
    direction = direction / np.linalg.norm(direction)
    offset = float((obj[close_step] - ee[close_step]) @ direction) if close_step is not None else None

    def outcome(failure: str) -> TrialOutcome:
        return TrialOutcome(bool(success) and not failure, failure, grasp_step, close_step, offset, min_distance)

    if nan_action:
        return outcome("nan_action")
    if success:
        return outcome("")
    if held.any():
        return outcome("dropped")
    # Tipped while still lying on the belt: the arm knocked it over. (An object that rides
    # off the belt's end tips as it falls; that is not counted.)
    tipped = np.asarray(log["object_tipped"], dtype=bool) & np.asarray(log["object_on_belt"], dtype=bool)
    if tipped.any():
        return outcome("knocked")
    if min_distance is None or min_distance > cfg.reach_radius:
        return outcome("no_reach")
    if close_step is None:
        return outcome("late")
    # offset < 0: the object is behind the fingertips along the direction of travel
    # (it has not arrived yet); offset > 0: it is ahead (it has passed).
    if offset < -cfg.align_tolerance:
        return outcome("early")
    if offset > cfg.align_tolerance:
        return outcome("late")
    return outcome("dropped")


def returned_home(joints: np.ndarray, cfg: LabelConfig = LabelConfig()) -> bool:
    """Whether the arm left its start posture and came back to wait there (paper section V-C).

    ``joints`` [T, J] are the measured joints (row 0: at reset, the start posture). The arm
    has "left" once j1..j4 deviate by more than ``leave_distance`` from row 0, and has
    "returned" when afterwards they stay within ``home_tolerance`` of it for
    ``home_wait_steps`` consecutive steps.
    """
    joints = np.asarray(joints, dtype=np.float64)
    if joints.shape[0] < 2:
        return False
    deviation = np.abs(joints[:, :4] - joints[0, :4]).max(axis=1)
    left = np.nonzero(deviation > cfg.leave_distance)[0]
    if not left.size:
        return False
    run = 0
    for at_home in deviation[left[0]:] <= cfg.home_tolerance:
        run = run + 1 if at_home else 0
        if run >= cfg.home_wait_steps:
            return True
    return False


__all__ = [
    "LabelConfig", "TrialOutcome", "closing_steps", "held_mask", "label_trial", "returned_home",
]
