"""Many closed-loop trials in lock-step, in worker processes.

A *batch* of B trials runs on B environments side by side: at each 10 Hz step the B
observations are stacked and one batched ``policy.step`` serves all of them (the
policy's recurrent state has one row per trial, and rows never mix), then each env is
stepped with its own clipped command. On a CPU the saving is the per-call overhead of
the network; on a GPU it is most of the inference time.

Batches run in worker processes (``spawn``), each with ``torch.set_num_threads(1)``, so
N workers use N cores and never oversubscribe them. The batches are fixed by the trial
list and ``batch_size`` alone, never by the number of workers or by which batches were
already done, so the rows are the same however the work is spread or resumed.

A trial does not depend on the batch it ran in, bit for bit: its record is a function
of the policy, its seed and reset options, and the twin's config only. ``Policy.step``
computes every row in network calls of one fixed shape
(:data:`movgrasp.models.runtime.MODEL_ROWS` rows), so a row's numbers do not depend on
the batch size, its place in the batch or the other rows; physics and rendering are per
env, and each env is reset with its trial's own seed, so reusing an env for later
trials changes nothing. The same trial run alone
(:func:`movgrasp.rollout.loop.run_trial`), in any batch size and over any number of
workers gives the same commands, states and outcome
(``tests/rollout/test_batch_invariance.py``).

With ``executor="ray"`` the same batches run on Ray actors instead of local processes: a
private one-machine Ray (``ray_address="local"``) or a running cluster (``"auto"`` or
``host:port``), one actor of 1 CPU per worker, each holding its policy and envs. Since the
batches and their rows do not depend on where they run, the results are the same bits
(``tests/rollout/test_ray_grid.py``).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np

from movgrasp.errors import ConfigError
from movgrasp.rollout.loop import (
    LoopConfig,
    PolicyLike,
    StepRecorder,
    TrialLog,
    bind_and_reset,
    clip_command,
    command_limits,
)


@dataclass(frozen=True)
class TrialJob:
    """One trial for the env: reset ``seed`` and ``options``, at most ``steps`` steps."""

    seed: int
    options: Mapping[str, Any]
    steps: int
    meta: Mapping[str, Any]


def run_lockstep(
    envs: Sequence[Any], policy: PolicyLike, jobs: Sequence[TrialJob], cfg: LoopConfig = LoopConfig()
) -> list[TrialLog]:
    """Run ``jobs`` (at most ``len(envs)``) in lock-step: one batched ``policy.step`` per control step.

    Trials that end early (``terminated``/``truncated``, a non-finite command, or a
    shorter ``steps``) stop stepping their env; their policy row keeps receiving the
    last observation so the batch shape stays fixed, and its output is discarded.
    """
    if not jobs:
        return []
    if len(jobs) > len(envs):
        raise ConfigError(f"run_lockstep: {len(jobs)} trials but only {len(envs)} envs")
    if any(job.steps < 1 for job in jobs):
        raise ConfigError("episode_steps: expected at least 1 step per trial")
    n = len(jobs)
    low, high = command_limits(envs[0])
    max_change = cfg.validate(low.shape[0])
    observations, infos = [], []
    for env, job in zip(envs, jobs):
        obs, info = env.reset(seed=int(job.seed), options=dict(job.options))
        observations.append(obs)
        infos.append(info)
    bind_and_reset(policy, list(envs[:n]))
    observe_info = getattr(policy, "observe_info", None)
    recorders = [StepRecorder(cfg.record_images) for _ in range(n)]
    previous = [np.asarray(obs["joints"], dtype=np.float64) for obs in observations]
    active = np.ones(n, dtype=bool)
    steps_taken = np.zeros(n, dtype=np.int64)
    for _ in range(max(job.steps for job in jobs)):
        for i in np.nonzero(active)[0]:
            recorders[i].observe(observations[i])
        if observe_info is not None:
            observe_info(infos)
        images = np.stack([np.asarray(obs["image"]) for obs in observations])
        joints = np.stack([np.asarray(obs["joints"], dtype=np.float32) for obs in observations])
        raw = np.asarray(policy.step(images, joints), dtype=np.float32).reshape(n, -1)
        if raw.shape[1] != low.shape[0]:
            raise ConfigError(f"policy: step returned {raw.shape[1]} command entries, the env takes {low.shape[0]}")
        for i in np.nonzero(active)[0]:
            if not np.all(np.isfinite(raw[i])):
                recorders[i].command(raw[i], None)
                recorders[i].nan_action = True
                active[i] = False
                continue
            sent = clip_command(raw[i], previous[i], low, high, max_change).astype(np.float32)
            recorders[i].command(raw[i], sent)
            obs, _, terminated, truncated, info = envs[i].step(sent)
            recorders[i].stepped(info)
            observations[i] = obs
            infos[i] = info
            previous[i] = sent.astype(np.float64)
            steps_taken[i] += 1
            if terminated or truncated or steps_taken[i] >= jobs[i].steps:
                active[i] = False
        if not active.any():
            break
    return [rec.finish(job.meta) for rec, job in zip(recorders, jobs)]


# --------------------------------------------------------------------------- workers

#: Builds the policy inside a worker (must be picklable: a module-level function or a
#: functools.partial of one, e.g. ``partial(Policy.from_checkpoint, path)``).
PolicyFactory = Callable[[], PolicyLike]
#: Builds one environment for episodes of the given number of steps, inside a worker
#: (picklable, like :data:`PolicyFactory`).
EnvFactory = Callable[[int], Any]
#: Turns a batch's logs into what travels back to the parent (picklable).
Summarise = Callable[[list[TrialLog]], Any]


@dataclass(frozen=True)
class VectorConfig:
    """How trials are spread (``conf/eval/default.yaml``: ``workers``, ``batch_size``)."""

    #: Worker processes; 0 runs everything in this process (debugging, tests).
    workers: int = 2
    #: Trials per lock-step batch (one env each, one batched policy call per step).
    batch_size: int = 20
    #: Threads per worker for torch (and the in-process run); 1 keeps N workers on N cores.
    torch_threads: int = 1
    #: Where the workers run: ``processes`` (a local spawn pool) or ``ray`` (Ray actors).
    executor: str = "processes"
    #: With ``executor="ray"``: ``local`` starts a private Ray of ``workers`` CPUs here;
    #: ``auto`` or ``host:port`` joins a running cluster (``ray start --head``).
    ray_address: str = "local"

    def validate(self) -> "VectorConfig":
        for key in ("workers", "batch_size", "torch_threads"):
            value = getattr(self, key)
            minimum = 0 if key == "workers" else 1
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise ConfigError(f"eval.{key}: expected an integer >= {minimum}, got {value!r}")
        if self.executor not in EXECUTORS:
            raise ConfigError(f"eval.executor: {self.executor!r} (allowed: {', '.join(EXECUTORS)})")
        if not isinstance(self.ray_address, str) or not self.ray_address:
            raise ConfigError(f"eval.ray_address: expected local, auto or host:port, got {self.ray_address!r}")
        return self


#: Where :func:`run_batches` runs its workers.
EXECUTORS = ("processes", "ray")


def make_batches(jobs: Sequence[TrialJob], batch_size: int) -> list[list[int]]:
    """Indices of ``jobs`` in consecutive batches of ``batch_size``; a batch never mixes episode lengths."""
    batches: list[list[int]] = []
    current: list[int] = []
    for i, job in enumerate(jobs):
        if current and (len(current) == batch_size or jobs[current[0]].steps != job.steps):
            batches.append(current)
            current = []
        current.append(i)
    if current:
        batches.append(current)
    return batches


class _Worker:
    """Per-process state: one policy, and envs created on first use and reused."""

    def __init__(self, policy_factory: PolicyFactory, env_factory: EnvFactory, loop: LoopConfig, threads: int) -> None:
        set_torch_threads(threads)
        self.policy = policy_factory()
        self.env_factory = env_factory
        self.envs: dict[int, list[Any]] = {}
        self.loop = loop

    def run(self, jobs: Sequence[TrialJob], summarise: Summarise) -> Any:
        steps = jobs[0].steps
        envs = self.envs.setdefault(steps, [])
        while len(envs) < len(jobs):
            envs.append(self.env_factory(steps))
        return summarise(run_lockstep(envs, self.policy, jobs, self.loop))

    def run_batch(self, key: Any, jobs: Sequence[TrialJob], summarise: Summarise) -> tuple[Any, Any]:
        return key, self.run(jobs, summarise)

    def close(self) -> None:
        for envs in self.envs.values():
            for env in envs:
                close = getattr(env, "close", None)
                if close is not None:
                    close()
        self.envs = {}


_WORKER: _Worker | None = None


def set_torch_threads(threads: int) -> int | None:
    """Set torch's intra-op threads; returns the previous count (None without torch)."""
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return None
    previous = torch.get_num_threads()
    torch.set_num_threads(int(threads))
    return previous


def _init_worker(policy_factory: PolicyFactory, env_factory: EnvFactory, loop: LoopConfig, threads: int) -> None:
    global _WORKER
    _WORKER = _Worker(policy_factory, env_factory, loop, threads)


def _run_batch(key: Any, jobs: Sequence[TrialJob], summarise: Summarise) -> tuple[Any, Any]:
    if _WORKER is None:  # the pool initializer sets it
        raise RuntimeError("rollout worker used before its initializer ran")
    return key, _WORKER.run_batch(key, jobs, summarise)[1]


def run_batches(
    batches: Mapping[Any, Sequence[TrialJob]],
    policy_factory: PolicyFactory,
    env_factory: EnvFactory,
    summarise: Summarise,
    loop: LoopConfig = LoopConfig(),
    vector: VectorConfig = VectorConfig(),
) -> Iterator[tuple[Any, Any]]:
    """Run each batch in lock-step; yield ``(key, summarise(logs))`` as batches finish.

    With ``vector.workers == 0`` everything runs here, in order; otherwise in a
    ``spawn`` process pool of ``min(workers, len(batches))`` processes, or as many Ray
    actors (``vector.executor == "ray"``), in completion order (callers order the
    results by key).
    """
    vector.validate()
    if not batches:
        return
    workers = min(vector.workers, len(batches))
    if workers > 0 and vector.executor == "ray":
        yield from _run_on_ray(batches, policy_factory, env_factory, summarise, loop, vector, workers)
        return
    if workers == 0:
        previous = set_torch_threads(vector.torch_threads)
        worker = _Worker(policy_factory, env_factory, loop, vector.torch_threads)
        try:
            for key, jobs in batches.items():
                yield key, worker.run(jobs, summarise)
        finally:
            worker.close()
            if previous is not None:
                set_torch_threads(previous)
        return
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=context,
        initializer=_init_worker,
        initargs=(policy_factory, env_factory, loop, vector.torch_threads),
    ) as pool:
        futures = [pool.submit(_run_batch, key, jobs, summarise) for key, jobs in batches.items()]
        try:
            for future in as_completed(futures):
                yield future.result()
        except BaseException:
            # Interrupted (or a batch failed): drop the batches not started yet; finished
            # ones are already kept by the caller, so a re-run resumes from them.
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _run_on_ray(
    batches: Mapping[Any, Sequence[TrialJob]],
    policy_factory: PolicyFactory,
    env_factory: EnvFactory,
    summarise: Summarise,
    loop: LoopConfig,
    vector: VectorConfig,
    workers: int,
) -> Iterator[tuple[Any, Any]]:
    """:func:`run_batches` on ``workers`` Ray actors (each 1 CPU, one :class:`_Worker`), in completion order."""
    try:
        import ray
        from ray.util import ActorPool
    except ImportError:
        raise ConfigError("eval.executor: ray needs the ray package (make setup installs it)") from None
    started = not ray.is_initialized()
    if started:
        if vector.ray_address == "local":
            ray.init(address="local", num_cpus=workers, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=vector.ray_address, log_to_driver=False)
    actors = [ray.remote(num_cpus=1)(_Worker).remote(policy_factory, env_factory, loop, vector.torch_threads)
              for _ in range(workers)]
    try:
        pool = ActorPool(actors)
        yield from pool.map_unordered(lambda actor, item: actor.run_batch.remote(item[0], item[1], summarise),
                                      list(batches.items()))
    finally:
        for actor in actors:
            ray.kill(actor)
        if started:
            ray.shutdown()


__all__ = [
    "EXECUTORS", "EnvFactory", "PolicyFactory", "TrialJob", "VectorConfig", "make_batches", "run_batches",
    "run_lockstep", "set_torch_threads",
]
