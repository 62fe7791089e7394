"""studies/dagger.py: rollouts become training sequences with the demonstrations' commands as targets."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from movgrasp.data.augmentation import AugmentConfig, DatasetSpec
from movgrasp.data.building import build_datasets
from movgrasp.data.dataset import load_dataset, save_dataset
from movgrasp.data.episode import Episode, write_episode
from movgrasp.errors import DataFormatError
from movgrasp.rollout.loop import TrialLog

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("dagger_study", ROOT / "studies" / "dagger.py")
dagger = importlib.util.module_from_spec(spec)
spec.loader.exec_module(dagger)


def _episode(steps: int, lane: str, seed: int) -> Episode:
    t = np.arange(steps)
    joints = np.repeat(t[:, None].astype(np.float32), 5, axis=1) / steps
    commands = joints + 0.01
    return Episode(images=np.zeros((steps, 64, 128, 3), np.uint8), joints=joints, commands=commands,
                   timestamps=t / 10.0, meta={"source": "sim", "lane": lane, "fps": 10, "belt_rpm": 50.0,
                                              "delay_steps": 0, "seed": seed})


def _log(steps: int, value: int, between_from: int | None = None) -> TrialLog:
    between = np.arange(steps) >= (steps if between_from is None else between_from)
    return TrialLog(joints=np.full((steps, 5), value / 255, np.float32), raw_commands=np.zeros((steps, 5), np.float32),
                    commands=np.zeros((steps, 5), np.float32), info={"object_between_fingers": between},
                    images=np.full((steps, 64, 128, 3), value, np.uint8))


@pytest.fixture
def dataset(tmp_path):
    for folder in ("slow", "manual"):
        (tmp_path / folder).mkdir()
        for k, lane in enumerate("AC"):
            write_episode(tmp_path / folder / f"{lane}.npz", _episode(40, lane, seed=1000 * k))
    spec = DatasetSpec("slow", (1.0, 2.0), (0, 5))
    config = AugmentConfig(proposed=spec, test=DatasetSpec("slow"), length=40, input_dir=str(tmp_path), figure=None)
    return build_datasets(config)["proposed"]


def test_each_rollout_is_a_sequence_of_its_own_frames_and_joints_with_the_demonstrations_commands(dataset, tmp_path):
    chosen = [1, 2]  # a ratio-1 sequence (40 real steps) and a ratio-2 one (20 real steps)
    real = [int(dataset.mask[i].sum()) for i in chosen]
    logs = [_log(40, 50), _log(15, 200)]  # the second rollout stopped early: only its 15 steps are real
    out = dagger.aggregate(dataset, chosen, logs)
    n = len(dataset)
    assert len(out) == n + 2 and out.frames.shape[0] == dataset.frames.shape[0] + real[0] + 15
    for k, (i, log) in enumerate(zip(chosen, logs)):
        row, steps = n + k, min(real[k], log.steps)
        assert out.mask[row].sum() == steps
        frames = out.frames[out.frame_index[row, :steps]]
        assert (frames == log.images[:steps]).all()  # the rollout's frames, in order
        np.testing.assert_array_equal(out.joints[row, :steps], log.joints[:steps])
        np.testing.assert_array_equal(out.commands[row, :steps], dataset.commands[i, :steps])  # the demonstration's targets
        assert out.speed_ratio[row] == dataset.speed_ratio[i] and out.delay_steps[row] == dataset.delay_steps[i]
        assert out.meta["sources"][out.source[row]]["meta"]["rollout_of_sequence"] == i
    for key in ("frames", "frame_index", "joints", "commands", "mask"):  # the training sequences come first, unchanged
        np.testing.assert_array_equal(getattr(out, key)[: getattr(dataset, key).shape[0]], getattr(dataset, key))
    save_dataset(tmp_path / "proposed.npz", out)
    assert len(load_dataset(tmp_path / "proposed.npz")) == n + 2  # a valid dataset file the train stage reads


def test_a_rollout_without_frames_is_refused(dataset):
    log = _log(40, 50)
    log.images = log.images[:0]
    with pytest.raises(DataFormatError, match="aggregate"):
        dagger.aggregate(dataset, [0], [log])


def test_the_approach_ends_where_the_demonstration_closes_the_gripper(dataset):
    gripper = np.r_[np.full(12, 0.017), np.full(8, -0.010)]
    commands = np.zeros((20, 5), np.float32)
    commands[:, 4] = gripper
    assert dagger.closing_step(commands) == 12
    assert dagger.closing_step(np.zeros((20, 5), np.float32)) == 20  # never closes: every step
    i = 1
    dataset.commands[i, :, 4] = np.where(np.arange(dataset.commands.shape[1]) < 9, 0.017, -0.010)
    out = dagger.aggregate(dataset, [i], [_log(40, 50)], until_close=True)
    assert out.mask[-1].sum() == 9  # only the steps before the demonstration closes
    assert dagger.aggregate(dataset, [i], [_log(40, 50)]).mask[-1].sum() == dataset.mask[i].sum()


def test_labels_follow_the_rollouts_own_grasp():
    commands = np.zeros((10, 5), np.float32)
    commands[:, 0] = np.arange(10)  # the arm's label tells the demonstration's step
    commands[:, 4] = np.where(np.arange(10) < 5, 0.017, -0.010)  # the demonstration closes at step 5
    between = np.zeros(10, bool)
    between[2:] = True  # the rollout has the object between its fingers after step 2: closes at step 3
    labels, steps = dagger.grasp_aligned(commands, between)
    assert steps == 8 and list(labels[:, 0]) == [0, 1, 2, 5, 6, 7, 8, 9]
    assert list(labels[:, 4] < 0) == [False] * 3 + [True] * 5
    between[:] = False
    between[7:] = True  # later than the demonstration: wait at its grasp pose with open fingers until step 8
    labels, steps = dagger.grasp_aligned(commands, between)
    assert steps == 10 and list(labels[:, 0]) == [0, 1, 2, 3, 4, 5, 5, 5, 5, 6]
    assert list(labels[:, 4] < 0) == [False] * 8 + [True] * 2
    labels, steps = dagger.grasp_aligned(commands, np.zeros(10, bool))  # never there: the approach only
    assert steps == 5 and list(labels[:, 0]) == [0, 1, 2, 3, 4]


def test_a_rollout_that_grasps_earlier_gets_the_demonstrations_close_lift_and_return_from_then_on(dataset):
    i = 1
    dataset.commands[i, :, 4] = np.where(np.arange(dataset.commands.shape[1]) < 20, 0.017, -0.010)
    out = dagger.aggregate(dataset, [i], [_log(40, 50, between_from=9)], at_grasp=True)
    real = int(dataset.mask[i].sum())
    assert out.mask[-1].sum() == 10 + real - 20  # 10 steps of approach, then the demonstration from its close on
    np.testing.assert_array_equal(out.commands[-1, :10], dataset.commands[i, :10])
    np.testing.assert_array_equal(out.commands[-1, 10:10 + real - 20], dataset.commands[i, 20:real])
