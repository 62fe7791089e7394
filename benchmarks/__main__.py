"""``python -m benchmarks [--quick] [--out reports] [--skip SECTION ...] [--build-smoke] [--profile]``.

Runs every benchmark in order (teaching logs, world, augmentation, training, policies,
episode, lock-step, evaluation grid, ``dvc repro``) with the composed config
(``params.yaml``: the paper's settings) and writes ``<out>/benchmarks.json`` and
``<out>/benchmarks.md``. ``--quick`` shrinks every repeat count, the training (3 epochs)
and the grid (4 episodes, in process) to check the harness in well under two minutes;
its figures are not comparable with the targets. Scratch files go to a temporary folder
(``--workdir`` to keep them). A section that fails is recorded under ``errors`` and the
exit code is 1; the files are written regardless.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any, Callable

SECTIONS = ("world", "augment", "train", "policy", "episode", "lockstep", "eval", "repro")


@dataclasses.dataclass(frozen=True)
class Sizes:
    """Repeat counts and problem sizes of one run (full = what the targets refer to)."""

    render_frames: int = 500
    physics_repeats: int = 10
    episode_repeats: int = 10
    policy_episodes: int = 10  # x 140 steps per model kind
    transformer_episodes: int = 5
    augment_repeats: int = 10
    train_epochs_timed: int = 20
    train_max_epochs: int | None = None  # None: the config's (paper: 600)
    lockstep_trials: int = 20
    lockstep_steps: int = 140
    lockstep_repeats: int = 3
    repro_repeats: int = 3
    quick_grid: bool = False


QUICK = Sizes(render_frames=50, physics_repeats=2, episode_repeats=1, policy_episodes=1, transformer_episodes=1,
              augment_repeats=2, train_epochs_timed=3, train_max_epochs=3, lockstep_trials=4, lockstep_steps=30, lockstep_repeats=2,
              repro_repeats=1, quick_grid=True)

#: The grid ``--quick`` evaluates instead of Table I (4 episodes in this process).
QUICK_GRID = {"workers": 0, "batch_size": 4, "record_images": False,
              "tasks": {"table1": {"conditions": ["fixed-50", "step-50-100"], "lanes": ["A", "B"], "trials": 1}}}


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for key, value in over.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_params(path: Path) -> dict[str, Any]:
    """The composed config (``params.yaml``); an empty mapping (library defaults) when absent."""
    if not path.is_file():
        return {}
    import yaml

    with open(path) as fh:
        return yaml.safe_load(fh) or {}


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes: check the harness (figures not comparable)")
    parser.add_argument("--out", default="reports", help="folder for benchmarks.json and benchmarks.md")
    parser.add_argument("--params", default="params.yaml", help="composed config to take the settings from")
    parser.add_argument("--repo", default=".", help="repository root (data/, models/, dvc.lock)")
    parser.add_argument("--workdir", default=None, help="keep scratch files here (default: a temporary folder)")
    parser.add_argument("--skip", nargs="*", default=[], choices=SECTIONS, help="sections to leave out")
    parser.add_argument("--build-smoke", action="store_true",
                        help="repro_noop_s: build a scratch smoke repo when no up-to-date repository is found")
    parser.add_argument("--profile", action="store_true", help="also print a cProfile of one episode and one lock-step batch")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    sizes = QUICK if args.quick else Sizes()
    start_all = time.perf_counter()

    import numpy as np
    import torch

    from benchmarks import machine_info
    from benchmarks import pipeline, policy as policy_bench, world as world_bench
    from benchmarks.report import write_outputs
    from movgrasp.data.augmentation import AugmentConfig, augment_config_from_dict
    from movgrasp.data.episode import read_episode
    from movgrasp.models import JointNormalizer, Policy, model_config_from_mapping
    from movgrasp.models.lightning_module import (
        TrainConfig, TrainerConfig, train_config_from_mapping, trainer_config_from_mapping,
    )
    from movgrasp.rollout.backends import make_sim_env
    from movgrasp.rollout.loop import LoopConfig
    from movgrasp.teleop.operator import OperatorConfig
    from movgrasp.world import WorldConfig

    machine = machine_info()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    repo = Path(args.repo).resolve()
    params = load_params(repo / args.params if not Path(args.params).is_absolute() else Path(args.params))
    world = WorldConfig.from_dict(params.get("world") or {})
    operator = OperatorConfig.from_dict((params.get("operator") or {}).get("careful", {}), "operator.careful") \
        if (params.get("operator") or {}).get("careful") else OperatorConfig()
    augment_cfg = augment_config_from_dict(params["augment"]) if params.get("augment") else AugmentConfig()
    catalogue = params.get("models") or {k: {"kind": k} for k in ("lstm", "gru", "ffn", "tdnn")}
    models = {k: model_config_from_mapping(v, f"models.{k}") for k, v in catalogue.items()}
    # proposed-lstm is timed: the per-method overrides (conventional's budget) do not apply.
    train_values = {k: v for k, v in (params.get("train") or {}).items() if k != "per_method"}
    train_cfg = train_config_from_mapping(train_values) if train_values else TrainConfig()
    trainer_cfg = trainer_config_from_mapping(params["trainer"]) if params.get("trainer") else TrainerConfig()
    if sizes.train_max_epochs is not None:
        train_cfg = dataclasses.replace(train_cfg, max_epochs=sizes.train_max_epochs)
    eval_raw = dict(params.get("eval") or {})
    if sizes.quick_grid:
        eval_raw = _merge(eval_raw, QUICK_GRID)
    loop = LoopConfig(max_step_change=tuple(eval_raw.get("max_step_change", LoopConfig.max_step_change)))
    steps = world.episode_steps

    workdir = Path(args.workdir) if args.workdir else Path(tempfile.mkdtemp(prefix="movgrasp-bench-"))
    workdir.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"machine": machine}
    settings: dict[str, Any] = {"quick": bool(args.quick), "sizes": dataclasses.asdict(sizes), "torch_threads": 1,
                                "episode_steps": steps, "params": str(args.params), "skipped_sections": list(args.skip)}
    results["settings"] = settings
    errors: dict[str, str] = {}

    def section(name: str, fn: Callable[[], None]) -> None:
        if name in args.skip:
            return
        t0 = time.perf_counter()
        print(f"benchmarks: {name} ...", file=sys.stderr, flush=True)
        try:
            fn()
        except Exception as exc:  # noqa: BLE001 - recorded, the other sections still run
            errors[name] = f"{type(exc).__name__}: {exc}"
            traceback.print_exc()
        print(f"benchmarks: {name} done in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)

    env = world_bench.make_env(world)
    state: dict[str, Any] = {}
    try:
        # Teaching logs first: the physics replays their commands, the policies see their frames.
        logs = pipeline.source_logs(repo, workdir, env, operator)
        settings["source_logs"] = logs["provenance"]
        if "teach_episode_s" in logs:
            results["teach_episode_s"] = logs["teach_episode_s"]
        first = read_episode(sorted(Path(logs["folder"]).glob("*.npz"))[0])
        images, joints, commands = first.images, first.joints, first.commands

        def world_section() -> None:
            results["render_ms"] = world_bench.bench_render(env, sizes.render_frames)
            results["physics_episode_s"] = world_bench.bench_physics(env, commands, sizes.physics_repeats)

        def augment_section() -> None:
            results["augment_s"] = pipeline.bench_augment(Path(logs["folder"]), workdir / "datasets", augment_cfg,
                                                          sizes.augment_repeats)

        def training_paths() -> tuple[Path, Path, str]:
            real = repo / "data" / "datasets"
            if (real / "proposed.npz").is_file() and (real / f"{train_cfg.val_dataset}.npz").is_file():
                return real / "proposed.npz", real / f"{train_cfg.val_dataset}.npz", f"{real} (the pipeline's datasets)"
            ours = workdir / "datasets"
            if not (ours / "proposed.npz").is_file():
                pipeline.bench_augment(Path(logs["folder"]), ours, augment_cfg, 1)
            return ours / "proposed.npz", ours / "test.npz", f"augmented here from {logs['provenance']}"

        def train_section() -> None:
            train_path, val_path, where = training_paths()
            settings["training_data"] = where
            results["train_epoch_s"] = pipeline.bench_train_epoch(train_path, val_path, models["lstm"], train_cfg,
                                                                  sizes.train_epochs_timed)
            total = pipeline.bench_train_total(train_path, val_path, workdir / "models" / "proposed-lstm-s0",
                                               models["lstm"], train_cfg, trainer_cfg)
            results["train_total_s"] = total
            torch.set_num_threads(1)
            state["trained"] = Path(total["checkpoint"])

        def lstm_policy() -> tuple[Any, str, Path | None]:
            pipeline_ckpt = repo / "models" / "proposed-lstm-s0" / "best.ckpt"
            if pipeline_ckpt.is_file():
                return Policy.from_checkpoint(pipeline_ckpt), f"{pipeline_ckpt} (trained by the pipeline)", pipeline_ckpt
            trained = state.get("trained")
            if trained is not None and trained.is_file():
                epochs = train_cfg.max_epochs
                return Policy.from_checkpoint(trained), f"trained here for {epochs} epochs", trained
            normalizer = JointNormalizer(env.action_space.low.astype(np.float32), env.action_space.high.astype(np.float32))
            return policy_bench.untrained_policy(models["lstm"], normalizer), "untrained weights", None

        def policy_section() -> None:
            policy, where, ckpt = lstm_policy()
            state["policy"], state["checkpoint"] = policy, ckpt
            settings["lstm_policy"] = where
            settings["lstm_weights"] = "untrained" if ckpt is None else "trained"
            normalizer = policy.checkpoint.normalizer
            per_kind = policy_bench.bench_policies(models, normalizer, images, joints, sizes.policy_episodes,
                                                   lstm_policy=policy)
            results["policy_step_ms"] = per_kind
            results["policy_step_ms_p50"] = {k: v["median"] for k, v in per_kind.items()}
            results["policy_step_ms_p99"] = {k: v["p99"] for k, v in per_kind.items()}
            results["lstm_params"] = per_kind.get("lstm", {}).get("params")
            tr = policy_bench.bench_transformer(models["lstm"], normalizer, images, joints, sizes.transformer_episodes)
            results["transformer_step_ms"] = tr
            results["transformer_step_ms_p50"] = tr["median"]
            results["transformer_step_ms_p99"] = tr["p99"]
            results["transformer_params"] = tr["params"]

        def current_policy() -> Any:
            if "policy" not in state:
                policy, where, ckpt = lstm_policy()
                state["policy"], state["checkpoint"] = policy, ckpt
                settings["lstm_policy"], settings["lstm_weights"] = where, "untrained" if ckpt is None else "trained"
            return state["policy"]

        def episode_section() -> None:
            results["episode_s"] = world_bench.bench_episode(env, current_policy(), sizes.episode_repeats, steps, loop)
            try:
                floor = world_bench.episode_floor(results["physics_episode_s"]["median"], results["render_ms"]["median"],
                                                  results["policy_step_ms"]["lstm"]["median"], steps)
            except KeyError:
                return
            results["episode_floor_s"] = round(floor, 6)
            results["episode_over_floor"] = round(results["episode_s"]["median"] / floor, 4)

        def lockstep_section() -> None:
            factory = lambda n: make_sim_env(world, n)  # noqa: E731
            ls = pipeline.bench_lockstep(factory, current_policy(), sizes.lockstep_trials, sizes.lockstep_steps, loop,
                                         sizes.lockstep_repeats)
            results["lockstep"] = ls
            results["lockstep_speedup"] = ls["speedup"]

        def eval_section() -> None:
            current_policy()
            ckpt = state.get("checkpoint")
            if ckpt is None:
                ckpt = workdir / "untrained-lstm.ckpt"
                _save_untrained(state["policy"], ckpt)
            settings["eval_policy"] = str(ckpt)
            results["eval_grid_s"] = pipeline.bench_eval_grid(ckpt, eval_raw, world, workdir / "results")

        def repro_section() -> None:
            candidates = [repo, repo / ".smoke" / "repo"]
            results["repro_noop_s"] = pipeline.bench_repro(
                candidates, sizes.repro_repeats, workdir / "smoke" if args.build_smoke else None)

        section("world", world_section)
        section("augment", augment_section)
        section("train", train_section)
        section("policy", policy_section)
        section("episode", episode_section)
        section("lockstep", lockstep_section)
        section("eval", eval_section)
        section("repro", repro_section)
        if args.profile:
            from benchmarks.profiling import profile_episode, profile_lockstep

            print(profile_episode(env, current_policy(), steps, loop))
            print(profile_lockstep(lambda n: make_sim_env(world, n), current_policy(), sizes.lockstep_trials,
                                   sizes.lockstep_steps, loop))
    finally:
        env.close()
        if not args.workdir:
            shutil.rmtree(workdir, ignore_errors=True)
    try:
        machine["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        machine["load_average_end"] = None
    results["errors"] = errors
    results["bench_total_s"] = round(time.perf_counter() - start_all, 3)
    json_path, md_path = write_outputs(results, Path(args.out))
    print(f"benchmarks: wrote {json_path} and {md_path} in {results['bench_total_s']:.0f} s", file=sys.stderr)
    return 1 if errors else 0


def _save_untrained(policy: Any, path: Path) -> None:
    """A checkpoint of an untrained policy, so the evaluation stage's loader can read it."""
    from movgrasp.models.checkpoint import checkpoint_meta, save_checkpoint

    ck = policy.checkpoint
    meta = checkpoint_meta(name="lstm", method="proposed", seed=0, model_config=ck.model_config, train_config={},
                           joint_input=ck.joint_input, normalizer=ck.normalizer, epoch=0)
    save_checkpoint(path, policy.model, meta)


if __name__ == "__main__":
    raise SystemExit(main())
