"""Closed-loop evaluation in the twin (paper section V): grid, control loop, lock-step
batching, failure labels and the ``evaluate`` stage's library entry.

``grid``            tasks, belt conditions, lanes, objects and seeded trials
``loop``            the backend-independent 10 Hz control loop with command clipping
``vector``          many trials in lock-step (one batched policy call per step), in workers
``labels``          failure labels (early, late, no_reach, dropped, knocked) from the recorded state
``open_loop``       open-loop replay of training sequences
``eval_config``     the ``eval`` config and its validated reader
``backends``        the twin's and the real arm's env helpers (reset options, arm facts)
``policy_sources``  the ideal controller and a trained checkpoint as policies
``summaries``       per-trial summaries, ``trials.csv`` rows, metrics and videos
``resume``          the resume cache (``out_dir/.partial/``)
``evaluation``      one policy over the configured tasks -> trials.csv, metrics.json, videos
"""

from movgrasp.rollout.grid import TrialSpec, build_trials, parse_grid
from movgrasp.rollout.labels import LabelConfig, label_trial
from movgrasp.rollout.loop import LoopConfig, PolicyLike, TrialLog, clip_command, run_trial
from movgrasp.rollout.vector import TrialJob, VectorConfig, run_lockstep

__all__ = [
    "LabelConfig", "LoopConfig", "PolicyLike",
    "TrialJob", "TrialLog", "TrialSpec", "VectorConfig", "build_trials", "clip_command", "label_trial",
    "parse_grid", "run_lockstep", "run_trial",
]
