"""The paper's names, defined once: the words that trials, configs and reports share.

Every package imports these from here. This module imports nothing, so the data,
robot and analysis packages can use the names without loading MuJoCo, Gymnasium or
torch (``movgrasp/world/__init__.py`` imports the first two).
"""

from __future__ import annotations

#: Failure labels of a closed-loop trial, as decided by :func:`movgrasp.rollout.labels.label_trial`
#: (the meaning of each is tabled there); a successful trial carries "".
FAILURE_LABELS: tuple[str, ...] = ("early", "late", "no_reach", "dropped", "knocked", "nan_action")
#: Columns of ``trials.csv``, in file order: the trials contract, written by ``evaluate``
#: (:mod:`movgrasp.rollout.evaluate`) and read by ``report`` (:mod:`movgrasp.analysis.trials`).
TRIAL_COLUMNS: tuple[str, ...] = (
    "method", "model", "seed", "task", "condition", "lane", "positions", "object",
    "trial", "trial_seed", "success", "failure", "grasp_time", "episode_time", "backend",
)


def run_name(method: str, model: str, seed: int) -> str:
    """The name of one trained policy, ``<method>-<model>-s<seed>``: its folder under ``models/`` and
    ``results/`` and its key in ``runs`` (params.yaml)."""
    return f"{method}-{model}-s{int(seed)}"
