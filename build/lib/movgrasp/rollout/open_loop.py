"""Open-loop replay of a training dataset in the twin: the data's own ceiling.

Each augmented sequence is a command trajectory recorded (and then re-timed) for one
belt speed, lane and release delay. Sent open loop to the twin in exactly that condition
(``fixed-<source rpm x speed ratio>``, or the step of a speed-change sequence at its change time, the source log's lane and object, the source's
release delay plus the sequence's added delay), a sequence that grasps shows the data contain a working
motion; a policy that only recognised which training sequence it is in and played it
back would grasp as often. A learned policy is judged against this ceiling on its own
training conditions before anything else (``reports/ablations.md``).

Two seeds per sequence: the source log's teaching seed (the same start jitter as the
demonstration, where the log records it) and a fresh trial seed ``seed_base + i``, so
the replay is also tried against a start it was not recorded on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from movgrasp.configs import config_from_mapping
from movgrasp.data.dataset import SequenceDataset
from movgrasp.errors import ConfigError
from movgrasp.world import WorldConfig
from movgrasp.world.env import ConveyorGraspEnv
from movgrasp.world.profiles import BeltProfile

@dataclass(frozen=True)
class ReplayConfig:
    """The ``replay`` stage's config (``conf/replay/default.yaml``)."""

    datasets: tuple[str, ...] = ("proposed", "conventional")  # <paths.datasets>/<name>.npz
    seed_base: int = 300000  # fresh trial seeds: seed_base + sequence
    limit: int | None = None  # replay only each dataset's first `limit` sequences; None = all

    @classmethod
    def from_mapping(cls, data: Any, key: str = "replay") -> "ReplayConfig":
        """Parse and check ``data`` (errors name ``key.<field>``)."""
        cfg = config_from_mapping(cls, data, key)
        if cfg.limit is not None and cfg.limit < 1:
            raise ConfigError(f"{key}.limit: {cfg.limit!r} must be null (every sequence) or a positive integer")
        if not cfg.datasets or not all(n and "/" not in n for n in cfg.datasets):
            raise ConfigError(f"{key}.datasets: {list(cfg.datasets)!r} must be a non-empty list of dataset names (file stems)")
        if cfg.seed_base < 0:
            raise ConfigError(f"{key}.seed_base: {cfg.seed_base!r} must be a non-negative integer")
        return cfg


#: Columns of the replay table (one row per sequence and seed).
REPLAY_COLUMNS = ("dataset", "sequence", "source", "lane", "object", "speed_ratio", "rpm", "delay_steps", "seed_kind",
                  "seed", "success")


@dataclass(frozen=True)
class ReplaySpec:
    sequence: int
    source: str
    lane: str
    object: str
    speed_ratio: float
    rpm: float
    delay_steps: int
    rpm_to: float | None = None  # speed-change sequences: the belt speed after the change ...
    change_s: float | None = None  # ... from this time of the episode on

    def profile(self) -> BeltProfile:
        if self.rpm_to is None:
            return BeltProfile.fixed(self.rpm)
        return BeltProfile.step(self.rpm, self.rpm_to, at_s=self.change_s)


def replay_specs(ds: SequenceDataset) -> list[ReplaySpec]:
    """The condition each sequence of ``ds`` was made for, from its source logs' meta."""
    specs = []
    changes = ds.meta.get("speed_changes") or [None] * len(ds)
    for i in range(len(ds)):
        source = ds.meta["sources"][int(ds.source[i])]
        meta = source.get("meta", {})
        ratio, rpm = float(ds.speed_ratio[i]), float(meta.get("belt_rpm", 50.0))
        change = {} if changes[i] is None else {"rpm_to": rpm * float(changes[i]["to"]),
                                                "change_s": int(changes[i]["at_step"]) / float(ds.fps)}
        specs.append(ReplaySpec(i, str(source["file"]), str(meta.get("lane", "C")), str(meta.get("object", "red_cylinder")),
                                ratio, rpm * ratio, int(meta.get("delay_steps", 0)) + int(ds.delay_steps[i]), **change))
    return specs


def replay_sequence(env: ConveyorGraspEnv, ds: SequenceDataset, spec: ReplaySpec, seed: int) -> bool:
    """Send sequence ``spec.sequence``'s commands open loop; the env's success at the end."""
    env.reset(seed=int(seed), options={"lane": spec.lane, "object": spec.object,
                                       "profile": spec.profile(),
                                       "release_delay_steps": spec.delay_steps})
    commands, mask = ds.commands[spec.sequence], ds.mask[spec.sequence]
    steps = env.config.episode_steps
    last = commands[0]
    info: dict = {}
    for t in range(steps):
        if t < len(mask) and mask[t]:
            last = commands[t]
        _, _, _, _, info = env.step(np.asarray(last, dtype=np.float32))
    return bool(info.get("is_success", False))


def replay_dataset(name: str, ds: SequenceDataset, world: WorldConfig, seed_base: int,
                   limit: int | None = None, progress=None) -> list[dict]:
    """Rows of :data:`REPLAY_COLUMNS` for the sequences of ``ds`` (the first ``limit``), teaching and fresh seeds.

    ``progress`` (e.g. a tqdm bar) is advanced by one per sequence.
    """
    env = ConveyorGraspEnv(world)
    rows = []
    try:
        for spec in replay_specs(ds)[:limit]:
            source_seed = ds.meta["sources"][int(ds.source[spec.sequence])].get("meta", {}).get("seed")
            seeds = [("fresh", seed_base + spec.sequence)]
            if isinstance(source_seed, int):
                seeds.insert(0, ("teaching", source_seed))
            for kind, seed in seeds:
                ok = replay_sequence(env, ds, spec, seed)
                rows.append({"dataset": name, "sequence": spec.sequence, "source": spec.source, "lane": spec.lane,
                             "object": spec.object, "speed_ratio": spec.speed_ratio, "rpm": spec.rpm,
                             "delay_steps": spec.delay_steps, "seed_kind": kind, "seed": int(seed), "success": int(ok)})
            if progress is not None:
                progress.update(1)
    finally:
        env.close()
    return rows


__all__ = ["REPLAY_COLUMNS", "ReplayConfig", "ReplaySpec", "replay_dataset", "replay_sequence", "replay_specs"]
