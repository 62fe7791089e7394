"""Where an episode's time goes: cProfile of one closed-loop episode and one lock-step batch.

``python -m benchmarks --quick --profile`` prints both tables (top functions by own time),
the figures behind the "where the time goes" section of ``docs/benchmarks.md``.
"""

from __future__ import annotations

import cProfile
import io
import pstats
from typing import Any, Callable

from benchmarks.world import EPISODE_SEED, trial_options
from movgrasp.rollout.loop import LoopConfig, run_trial
from movgrasp.rollout.vector import TrialJob, run_lockstep


def _table(profile: cProfile.Profile, title: str, top: int) -> str:
    out = io.StringIO()
    stats = pstats.Stats(profile, stream=out).strip_dirs().sort_stats("tottime")
    stats.print_stats(top)
    return f"== {title}\n{out.getvalue()}"


def profile_episode(env: Any, policy: Any, steps: int, loop: LoopConfig, top: int = 20) -> str:
    run_trial(env, policy, EPISODE_SEED, trial_options(0), steps, loop)  # warm-up
    profile = cProfile.Profile()
    profile.enable()
    run_trial(env, policy, EPISODE_SEED, trial_options(0), steps, loop)
    profile.disable()
    return _table(profile, f"one closed-loop episode ({steps} steps)", top)


def profile_lockstep(make_env: Callable[[int], Any], policy: Any, trials: int, steps: int, loop: LoopConfig,
                     top: int = 20) -> str:
    envs = [make_env(steps) for _ in range(trials)]
    jobs = [TrialJob(EPISODE_SEED + i, trial_options(i), steps, {"task": "table1"}) for i in range(trials)]
    try:
        for env, job in zip(envs, jobs):  # renderers are made on the first frame: not part of a batch
            env.reset(seed=job.seed, options=dict(job.options))
        profile = cProfile.Profile()
        profile.enable()
        run_lockstep(envs, policy, jobs, loop)
        profile.disable()
    finally:
        for env in envs:
            env.close()
    return _table(profile, f"one lock-step batch ({trials} trials x {steps} steps)", top)
