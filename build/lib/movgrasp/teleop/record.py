"""Teaching in the twin: run the scripted operator, log episodes, reteach failures.

Paper Sec. IV-B: the robot is taught by teleoperation to grasp the moving object once at
each of three positions at 50 rpm (the proposed method's ``slow`` set, 3 demonstrations);
the conventional method's ``manual`` set is 27 demonstrations taught at 50/75/100 rpm with
release delays of 0/+10/+20 steps at the same three positions. A failed attempt is taught
again, as a person would; the retry count goes into the episode's ``meta``.

Teaching seeds: demonstration ``i`` of a set, attempt ``k`` uses
``seed + set_offset + 1000 * i + k`` (all below :data:`EVALUATION_SEED_BASE`, so no
evaluation trial repeats a demonstration).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from movgrasp.data.episode import Episode, write_episode
from movgrasp.configs import config_from_mapping
from movgrasp.errors import ConfigError, MovgraspError
from movgrasp.io import atomic_dirs
from movgrasp.teleop.operator import OperatorConfig, ScriptedOperator
from movgrasp.vocabulary import LANES, TAUGHT_LANES
from movgrasp.world.config import WorldConfig
from movgrasp.world.env import ConveyorGraspEnv
from movgrasp.world.objects import OBJECTS
from movgrasp.world.profiles import BeltProfile

EVALUATION_SEED_BASE = 100000
#: Where the teach stage's demonstrations come from (``teach.source``).
TEACH_SOURCES = ("sim", "hardware")
SET_OFFSETS = {"slow": 0, "manual": 50000}
FORMAT_VERSION = 1


@dataclass
class TeachConfig:
    """Mirrors ``conf/teach/default.yaml``."""

    slow_dir: str = "data/raw/slow"
    manual_dir: str = "data/raw/manual"
    object: str = "red_cylinder"
    slow_lanes: list[str] = field(default_factory=lambda: list(TAUGHT_LANES))
    slow_rpm: float = 50.0
    manual_lanes: list[str] = field(default_factory=lambda: list(TAUGHT_LANES))
    manual_rpms: list[float] = field(default_factory=lambda: [50.0, 75.0, 100.0])
    manual_delays: list[int] = field(default_factory=lambda: [0, 10, 20])
    manual_limit: int | None = None  # keep only the first N manual demonstrations (small configs)
    max_retries: int = 60
    seed: int = 0
    source: str = "sim"  # sim: the scripted operator in the twin; hardware: leader-follower on the real arm
    # DART (Laskey et al. 2017): Gaussian noise of this std [rad] added to j1..j4 of the
    # command the twin *executes*, while the log keeps the operator's own command. The
    # operator then corrects from states off its path, so the demonstrations show how to
    # recover from the errors a learned policy makes. 0 = none (the paper). Applied to
    # both the slow and the manual set alike.
    dart_noise_rad: float = 0.0

    def validate(self) -> "TeachConfig":
        if self.source not in TEACH_SOURCES:
            raise ConfigError(f"teach.source: {self.source!r} (allowed: {', '.join(TEACH_SOURCES)})")
        for key in ("slow_lanes", "manual_lanes"):
            lanes = getattr(self, key)
            if not lanes or any(lane not in LANES for lane in lanes):
                raise ConfigError(f"teach.{key} must be a non-empty list of lanes from {list(LANES)}, got {lanes!r}")
        if self.object not in OBJECTS:
            raise ConfigError(f"teach.object: unknown object {self.object!r}; allowed: {sorted(OBJECTS)}")
        for rpm in [self.slow_rpm, *self.manual_rpms]:
            if not isinstance(rpm, (int, float)) or rpm <= 0:
                raise ConfigError(f"teach.slow_rpm/manual_rpms must be > 0, got {rpm!r}")
        if not self.manual_rpms:
            raise ConfigError("teach.manual_rpms must not be empty")
        if not self.manual_delays or any((not isinstance(d, int)) or d < 0 for d in self.manual_delays):
            raise ConfigError(f"teach.manual_delays must be a non-empty list of integers >= 0, got {self.manual_delays!r}")
        if self.manual_limit is not None and (not isinstance(self.manual_limit, int) or self.manual_limit < 0):
            raise ConfigError(f"teach.manual_limit must be null or an integer >= 0, got {self.manual_limit!r}")
        if not isinstance(self.max_retries, int) or self.max_retries < 0:
            raise ConfigError(f"teach.max_retries must be an integer >= 0, got {self.max_retries!r}")
        if not isinstance(self.seed, int) or not 0 <= self.seed < EVALUATION_SEED_BASE - 60000:
            raise ConfigError(f"teach.seed must be an integer in [0, {EVALUATION_SEED_BASE - 60000}) (evaluation seeds start at {EVALUATION_SEED_BASE})")
        for key in ("slow_dir", "manual_dir"):
            if not isinstance(getattr(self, key), str) or not getattr(self, key):
                raise ConfigError(f"teach.{key} must be a folder path")
        if isinstance(self.dart_noise_rad, bool) or not isinstance(self.dart_noise_rad, (int, float)) or not 0 <= self.dart_noise_rad <= 0.35:
            raise ConfigError(f"teach.dart_noise_rad must be a number in [0, 0.35] rad, got {self.dart_noise_rad!r}")
        if self.source == "hardware" and self.dart_noise_rad > 0:
            raise ConfigError("teach.dart_noise_rad: noise injection is a twin-only option; set it to 0 with teach.source=hardware")
        return self

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "TeachConfig":
        """Build from the plain ``teach`` mapping; unknown keys and wrong types are errors naming the key."""
        return config_from_mapping(cls, values, "teach").validate()


@dataclass(frozen=True)
class DemoSpec:
    """One demonstration to teach."""

    set_name: str  # slow | manual
    index: int
    lane: str
    rpm: float
    delay_steps: int

    @property
    def file_name(self) -> str:
        return f"{self.set_name}_{self.index:02d}_{self.lane}_{self.rpm:03.0f}rpm_d{self.delay_steps:02d}.npz"


def demo_plan(cfg: TeachConfig) -> dict[str, list[DemoSpec]]:
    """The demonstrations of each set, in teaching order."""
    slow = [DemoSpec("slow", i, lane, float(cfg.slow_rpm), 0) for i, lane in enumerate(cfg.slow_lanes)]
    combos = list(itertools.product(cfg.manual_rpms, cfg.manual_delays, cfg.manual_lanes))
    manual = [DemoSpec("manual", i, lane, float(rpm), int(d)) for i, (rpm, d, lane) in enumerate(combos)]
    if cfg.manual_limit is not None:
        manual = manual[: cfg.manual_limit]
    return {"slow": slow, "manual": manual}


def run_episode(
    env: ConveyorGraspEnv, operator: ScriptedOperator, *, lane: str, profile: BeltProfile, object_name: str,
    delay_steps: int, seed: int, noise_rad: float = 0.0,
) -> tuple[Episode, dict[str, Any]]:
    """One teleoperated episode: obs[t] read, command[t] sent (DESIGN.md log format).

    ``noise_rad`` > 0 executes command[t] plus seeded Gaussian noise on j1..j4 (DART);
    the log keeps the operator's command.
    """
    cfg = env.config
    obs, info = env.reset(seed=seed, options={"lane": lane, "profile": profile, "object": object_name,
                                              "release_delay_steps": int(delay_steps)})
    operator.reset(seed, profile.rpms[0])
    steps = cfg.episode_steps
    images = np.empty((steps, cfg.image_height, cfg.image_width, 3), np.uint8)
    joints = np.empty((steps, 5), np.float32)
    commands = np.empty((steps, 5), np.float32)
    noise = np.random.default_rng([int(seed), 0xDA27]) if noise_rad > 0 else None
    for t in range(steps):
        images[t] = obs["image"]
        joints[t] = obs["joints"]
        command = operator.act(obs, info)
        commands[t] = env.robot.clip(command)
        executed = commands[t]
        if noise is not None:
            executed = commands[t].copy()
            executed[:4] += noise.normal(0.0, noise_rad, 4).astype(np.float32)
            executed = env.robot.clip(executed)
        obs, _, _, _, info = env.step(executed)
    timestamps = np.arange(steps, dtype=np.float64) * cfg.control_dt_s
    outcome = {"success": bool(info["is_success"]), "closed_at_s": operator.closed_at}
    return Episode(images=images, joints=joints, commands=commands, timestamps=timestamps, meta={}), outcome


def teach_demo(env, operator, spec: DemoSpec, cfg: TeachConfig, operator_cfg: OperatorConfig) -> Episode:
    """Teach one demonstration, reteaching failed attempts up to ``cfg.max_retries`` times."""
    profile = BeltProfile.fixed(spec.rpm)
    base = cfg.seed + SET_OFFSETS[spec.set_name] + 1000 * spec.index
    for attempt in range(cfg.max_retries + 1):
        seed = base + attempt
        episode, outcome = run_episode(env, operator, lane=spec.lane, profile=profile, object_name=cfg.object,
                                       delay_steps=spec.delay_steps, seed=seed, noise_rad=float(cfg.dart_noise_rad))
        if outcome["success"]:
            episode.meta = {
                "source": "sim",
                "set": spec.set_name,
                "index": spec.index,
                "lane": spec.lane,
                "belt_rpm": spec.rpm,
                "belt_profile": profile.to_dict(),
                "delay_steps": spec.delay_steps,
                "object": cfg.object,
                "seed": seed,
                "retries": attempt,
                "operator": operator_cfg.to_dict(),
                "world": env.config.to_dict(),
                "fps": round(1.0 / env.config.control_dt_s, 6),
                "grasp_time_s": outcome["closed_at_s"],
                "version": FORMAT_VERSION,
            }
            if cfg.dart_noise_rad > 0:  # only then: logs taught without noise keep their bytes
                episode.meta["dart_noise_rad"] = float(cfg.dart_noise_rad)
            return episode
    raise MovgraspError(
        f"teach: the {operator_cfg.name} operator failed demonstration {spec.file_name} "
        f"{cfg.max_retries + 1} times; raise teach.max_retries or check operator.{operator_cfg.name}"
    )


def teach(
    cfg: TeachConfig,
    world: WorldConfig,
    operators: dict[str, OperatorConfig],
    progress: Callable[[Iterable], Iterable] | None = None,
    root: str | Path = ".",
) -> dict[str, list[Path]]:
    """Teach the ``slow`` (careful operator) and ``manual`` (manual operator) sets.

    Both folders are replaced whole, together, once both sets are taught (stale files never
    survive; a failure or kill before then leaves both as they were).
    """
    cfg.validate()
    world.validate()
    for name in ("careful", "manual"):
        if name not in operators:
            raise ConfigError(f"operator.{name} is required (conf/operator/{name}.yaml)")
        operators[name].validate(f"operator.{name}")
    plan = demo_plan(cfg)
    env = ConveyorGraspEnv(world)
    written: dict[str, list[Path]] = {}
    sets = (("slow", cfg.slow_dir, "careful"), ("manual", cfg.manual_dir, "manual"))
    try:
        # Both sets are staged first and swapped in together: a failure or kill while
        # teaching the second set leaves the old slow/ and manual/ as they were.
        with atomic_dirs(*(Path(root) / folder for _, folder, _ in sets)) as tmps:
            for (set_name, folder, op_name), tmp in zip(sets, tmps):
                op_cfg = operators[op_name]
                operator = ScriptedOperator.for_env(env, op_cfg)
                target = Path(root) / folder
                specs = plan[set_name]
                iterator = progress(specs) if progress else specs
                paths = []
                for spec in iterator:
                    episode = teach_demo(env, operator, spec, cfg, op_cfg)
                    write_episode(Path(tmp) / spec.file_name, episode)
                    paths.append(target / spec.file_name)
                written[set_name] = paths
    finally:
        env.close()
    return written
