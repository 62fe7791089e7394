"""One round of DAgger-style aggregation with the demonstrations as the expert (a diagnostic).

The closed-loop study found the policy's state drifting off the demonstrations' once the arm
goes where no demonstration went (covariate shift). This study asks whether on-policy data
fixes that. For each chosen sequence of the training dataset, the trained policy runs
closed loop in the twin in exactly that sequence's condition (lane, belt speed, release
delay and teaching seed, as the open-loop replay sets it up: ``movgrasp.rollout.open_loop``),
so the object is where it was in the sequence at every step. The rollout's own frames and
measured joints become a new training sequence whose targets are the sequence's commands:
at every step, where the demonstration says the arm should be. No other expert is asked;
the labels come from the same three demonstrations and their augmentation::

    python studies/dagger.py --checkpoint <run>/best.ckpt --datasets <repro>/data/datasets \
        --out <dir>/datasets --delays 10

writes ``<out>/proposed.npz`` (the training sequences followed by the rollouts),
``<out>/test.npz`` (the validation set, copied) and ``<out>/rollouts.csv`` (each rollout's
condition and outcome: the policy's success on its own training conditions). Train on it
with ``paths.datasets=<out>``.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from movgrasp.data.dataset import SequenceDataset, load_dataset, save_dataset
from movgrasp.rollout.loop import LoopConfig, run_trial
from movgrasp.rollout.open_loop import replay_specs
from movgrasp.rollout.policy_sources import load_policy
from movgrasp.world import WorldConfig
from movgrasp.world.env import ConveyorGraspEnv


def rollout_sequences(ds: SequenceDataset, policy, chosen: list[int], world: WorldConfig) -> tuple[list[dict], list]:
    env = ConveyorGraspEnv(world)
    specs = replay_specs(ds)
    rows, logs = [], []
    try:
        for i in chosen:
            spec = specs[i]
            seed = int(ds.meta["sources"][int(ds.source[i])]["meta"]["seed"])
            options = {"lane": spec.lane, "object": spec.object, "profile": spec.profile(),
                       "release_delay_steps": spec.delay_steps}
            log = run_trial(env, policy, seed, options, world.episode_steps, LoopConfig(record_images=True))
            logs.append(log)
            rows.append({"sequence": i, "lane": spec.lane, "rpm": spec.rpm, "delay_steps": spec.delay_steps,
                         "seed": seed, "steps": log.steps, "success": int(log.success)})
    finally:
        env.close()
    return rows, logs


def closing_step(commands: np.ndarray) -> int:
    """The first step whose gripper command is nearer closed than open (the sequence's length if none)."""
    gripper = commands[:, -1]
    threshold = 0.5 * (float(gripper[0]) + float(gripper.min()))
    closed = np.flatnonzero(gripper < threshold) if gripper.min() < gripper[0] else np.array([], int)
    return int(closed[0]) if closed.size else len(gripper)


def grasp_aligned(commands: np.ndarray, between: np.ndarray) -> tuple[np.ndarray, int]:
    """The demonstration's commands re-timed to the rollout's grasp, and how many steps they cover.

    ``commands`` are one sequence's real steps, ``between[t]`` whether the rollout had the
    object between its fingers after step t (the twin's state). Until the step that first
    shows it, the labels are the demonstration's approach, time for time (held at its
    grasp pose, fingers open, if the rollout is later); from it on they are the
    demonstration's from its own closing step on (close, lift, return), shifted to start
    there. Without such a step only the steps before the demonstration
    closes are kept (the approach).
    """
    demo_close = closing_step(commands)
    hits = np.flatnonzero(between)
    if not hits.size or demo_close >= len(commands):
        return commands[: min(demo_close, len(between))], min(demo_close, len(between))
    grasp = int(hits[0]) + 1  # info after step t is what the observation of step t + 1 shows
    before = commands[np.minimum(np.arange(grasp), demo_close)].copy()
    before[demo_close:, -1] = commands[0, -1]  # later than the demonstration: wait at its grasp pose, fingers open
    after = commands[demo_close:]
    steps = min(len(between), grasp + len(after))
    labels = np.concatenate([before, after])[:steps]
    return labels, steps


def aggregate(ds: SequenceDataset, chosen: list[int], logs: list, until_close: bool = False,
              at_grasp: bool = False) -> SequenceDataset:
    """``ds`` followed by one sequence per rollout: its frames and joints, sequence ``i``'s commands.

    ``until_close``: keep only the rollout's steps before the demonstration closes the gripper.
    After a grasp the time-indexed labels contradict the rollout's own state (the policy
    may hold the object while the demonstration's gripper is still open), so the rollouts
    then teach the approach only.
    ``at_grasp``: re-time the labels to the rollout's own grasp (:func:`grasp_aligned`).
    """
    n, t = ds.frame_index.shape
    frames, index, joints = [ds.frames], [ds.frame_index], [ds.joints]
    commands, mask, source = [ds.commands], [ds.mask], [ds.source]
    sources = list(ds.meta["sources"])
    offset = ds.frames.shape[0]
    for i, log in zip(chosen, logs):
        real = int(min(ds.mask[i].sum(), log.steps))
        labels = ds.commands[i]
        if at_grasp:
            labels, real = grasp_aligned(ds.commands[i][ds.mask[i]], np.asarray(log.info["object_between_fingers"], bool))
            real = min(real, log.steps, t)
        elif until_close:
            real = min(real, closing_step(ds.commands[i][ds.mask[i]]))
        steps = np.minimum(np.arange(t), real - 1)  # the end padding repeats the last real step
        frames.append(log.images[:real])
        index.append((offset + steps)[None].astype(np.int32))
        joints.append(log.joints[steps][None].astype(np.float32))
        commands.append(np.asarray(labels)[steps][None].astype(np.float32))
        mask.append((np.arange(t) < real)[None])
        meta = dict(ds.meta["sources"][int(ds.source[i])]["meta"], rollout_of_sequence=int(i))
        sources.append({"file": f"rollout-{i:02d}", "steps": real, "frame_offset": offset, "meta": meta})
        source.append(np.array([len(sources) - 1], dtype=np.int32))
        offset += real
    meta = dict(ds.meta, sources=sources, name=ds.meta["name"],
                cropped_steps=list(ds.meta["cropped_steps"]) + [0] * len(chosen))
    out = SequenceDataset(
        frames=np.concatenate(frames), frame_index=np.concatenate(index), joints=np.concatenate(joints),
        commands=np.concatenate(commands), mask=np.concatenate(mask), source=np.concatenate(source),
        speed_ratio=np.concatenate([ds.speed_ratio, ds.speed_ratio[chosen]]),
        delay_steps=np.concatenate([ds.delay_steps, ds.delay_steps[chosen]]), meta=meta,
    )
    return out.validate("aggregate")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", type=Path, required=True)
    ap.add_argument("--datasets", type=Path, required=True, help="folder with proposed.npz and test.npz")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--delays", type=int, nargs="+", default=[10], help="roll out the sequences with these added delays")
    ap.add_argument("--until-close", action="store_true", help="keep each rollout's steps before the demonstration closes only")
    ap.add_argument("--at-grasp", action="store_true",
                    help="re-time the labels to the rollout's own grasp (object between the fingers; the twin's state)")
    args = ap.parse_args()
    for path in (args.checkpoint, args.datasets / "proposed.npz", args.datasets / "test.npz"):
        if not path.is_file():
            raise SystemExit(f"{path}: missing")
    ds = load_dataset(args.datasets / "proposed.npz")
    chosen = [i for i in range(len(ds)) if int(ds.delay_steps[i]) in args.delays]
    if not chosen:
        raise SystemExit(f"--delays {args.delays}: no sequence has these delays ({sorted(set(ds.delay_steps.tolist()))})")
    world_cfg = ds.meta["sources"][0]["meta"].get("world")
    world = WorldConfig.from_dict(world_cfg) if isinstance(world_cfg, dict) else WorldConfig()
    rows, logs = rollout_sequences(ds, load_policy(str(args.checkpoint)), chosen, world)
    out = aggregate(ds, chosen, logs, args.until_close, args.at_grasp)
    args.out.mkdir(parents=True, exist_ok=True)
    save_dataset(args.out / "proposed.npz", out)
    shutil.copy(args.datasets / "test.npz", args.out / "test.npz")
    table = pd.DataFrame(rows)
    print(table.to_string(index=False))
    table["kept_steps"] = out.mask[len(ds):].sum(axis=1)
    table.to_csv(args.out / "rollouts.csv", index=False, lineterminator="\n")
    print(json.dumps({"rollouts": len(rows), "successes": int(table["success"].sum()),
                      "sequences": len(out), "frames": int(out.frames.shape[0])}))


if __name__ == "__main__":
    main()
