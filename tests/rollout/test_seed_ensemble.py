"""Seed ensembles (movgrasp.seed_ensemble) and the pipeline's ensemble stage (movgrasp.ensemble)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from omegaconf import OmegaConf

from movgrasp.errors import CheckpointError, ConfigError
from movgrasp.models import EncoderConfig, JointNormalizer, ModelConfig, Policy, build_model, save_checkpoint
from movgrasp.models.checkpoint import checkpoint_meta
from movgrasp.models.networks import GripperConfig
from movgrasp.seed_ensemble import ENSEMBLE_SEED, EnsemblePolicy, combine


def _checkpoint(path: Path, seed: int, kind: str = "tdnn", gripper: str = "continuous", chunk: int = 3) -> Path:
    cfg = ModelConfig(kind=kind, encoder=EncoderConfig(kind="keypoint", channels=[4, 8], strides=[2, 2], num_keypoints=2),
                      hidden_dim=12, gripper=GripperConfig(mode=gripper), chunk=chunk)
    torch.manual_seed(seed)
    model = build_model(cfg).eval()
    rng = np.random.default_rng(seed)
    low = np.array([-1.0, -1.0, -1.0, -1.0, -0.01], np.float32)
    joints = (low + rng.random((3, 30, 5)) * (0.03 - 2 * low)).astype(np.float32)
    mask = np.ones((3, 30), bool)
    normalizer = JointNormalizer.fit([joints], [mask])
    meta = checkpoint_meta(name=kind, method="proposed", seed=seed, model_config=cfg, train_config={},
                           joint_input="measured", normalizer=normalizer)
    save_checkpoint(path, model, meta)
    return path


def test_combine_averages_the_arm_and_votes_the_gripper():
    commands = np.array([[[0.1, 0.2, 0.0, 0.0, -0.01]], [[0.3, 0.2, 0.0, 0.0, 0.02]], [[0.5, 0.5, 0.0, 0.0, -0.01]]],
                        np.float32)  # [M=3, B=1, J=5]; -0.01 is closed, 0.02 open
    plain = combine(commands, None)
    np.testing.assert_allclose(plain, commands.mean(0))
    voted = combine(commands, np.array([[True], [False], [True]]))
    np.testing.assert_allclose(voted[:, :4], commands.mean(0)[:, :4])
    assert voted[0, -1] == np.float32(-0.01)  # two of three closed
    voted = combine(commands, np.array([[True], [False], [False]]))
    assert voted[0, -1] == np.float32(0.02)  # one of three closed: open
    two = combine(commands[:2], np.array([[True], [False]]))
    assert two[0, -1] == np.float32(0.02)  # a tie stays open: more than half must close


@pytest.mark.parametrize("gripper", ["continuous", "hysteresis"])
def test_the_ensemble_sends_the_combination_of_its_members_stepped_alone(tmp_path, gripper):
    paths = [_checkpoint(tmp_path / f"m{k}.ckpt", seed=k, gripper=gripper) for k in range(3)]
    ensemble = EnsemblePolicy(paths)
    alone = [Policy.from_checkpoint(p) for p in paths]
    rng = np.random.default_rng(0)
    ensemble.reset(2)
    for p in alone:
        p.reset(2)
    for _ in range(6):  # more steps than a chunk: the members' chunk histories are their own
        image = rng.integers(0, 256, (2, 64, 128, 3), dtype=np.uint8)
        joints = rng.normal(0.0, 0.3, (2, 5)).astype(np.float32)
        got = ensemble.step(image, joints)
        commands = np.stack([p.step(image, joints) for p in alone])
        closed = None
        if gripper == "hysteresis":
            closed = np.stack([c[:, -1] == np.float32(p.checkpoint.normalizer.lower[-1]) for c, p in zip(commands, alone)])
        np.testing.assert_array_equal(got, combine(commands, closed))
        assert got.shape == (2, 5) and got.dtype == np.float32


def test_members_of_another_kind_too_few_or_missing_are_refused(tmp_path):
    tdnn = _checkpoint(tmp_path / "a.ckpt", seed=0)
    lstm = _checkpoint(tmp_path / "b.ckpt", seed=1, kind="lstm")
    with pytest.raises(CheckpointError, match=r"b\.ckpt: model 'lstm', the first member's is 'tdnn'$"):
        EnsemblePolicy([tdnn, lstm])
    with pytest.raises(ConfigError, match="at least two members"):
        EnsemblePolicy([tdnn])
    with pytest.raises(CheckpointError, match=r"missing\.ckpt: checkpoint not found"):
        EnsemblePolicy([tdnn, tmp_path / "missing.ckpt"])


def _stage_config(tmp_path: Path, conf: dict, checkpoint: Path, ensembles: dict, runs: dict | None = None):
    """A composed config as the ensemble stage reads it, with ``checkpoint`` as every run's validated.ckpt."""
    runs = runs or {f"proposed-lstm-s{k}": {"method": "proposed", "model": "lstm", "seed": k} for k in range(2)}
    for run in runs:
        (tmp_path / "models" / run).mkdir(parents=True, exist_ok=True)
        shutil.copyfile(checkpoint, tmp_path / "models" / run / "validated.ckpt")
    eval_conf = dict(conf, workers=0, record_images=False, run_tasks=["table1"])
    eval_conf["tasks"] = dict(conf["tasks"], table1=dict(conf["tasks"]["table1"], conditions=["fixed-75", "step-50-100"],
                                                         lanes=["C", "D"], trials=1, episode_steps=60))
    return OmegaConf.create({
        "runs": runs, "ensembles": ensembles, "ensemble": next(iter(ensembles), None), "eval": eval_conf, "world": {},
        "models": {"lstm": {}, "tdnn": {}}, "validation": {"seed_base": 200000, "trials": 1, "from_fraction": 0.6},
        "paths": {"models": str(tmp_path / "models"), "ensembles": str(tmp_path / "results" / "ensembles")}})


@pytest.mark.slow  # the tiny trained policy, and 2 x 2 x 4 episodes in the twin
def test_the_stage_runs_validation_and_table1_and_one_policy_twice_grasps_as_that_policy(tiny_checkpoint, conf,
                                                                                         tmp_path, world):
    from movgrasp.ensemble import ensemble_from_config
    from movgrasp.rollout.eval_config import RunInfo, eval_config_from_mapping
    from movgrasp.rollout.evaluation import evaluate_policy

    cfg = _stage_config(tmp_path, conf, tiny_checkpoint, {"proposed-lstm": ["proposed-lstm-s0", "proposed-lstm-s1"]})
    metrics = ensemble_from_config(cfg)
    assert set(metrics) == {"validation", "table1"} and metrics["table1"]["trials"] == 4
    folder = tmp_path / "results" / "ensembles" / "proposed-lstm"
    cols = ["condition", "lane", "trial_seed", "success", "failure", "grasp_time", "episode_time"]
    for part, seed_base in (("validation", 200000), ("table1", None)):
        got = pd.read_csv(folder / part / "trials.csv", keep_default_na=False)
        assert (got.seed == ENSEMBLE_SEED).all() and len(got) == 4 and set(got.task) == {"table1"}
        raw = {k: v for k, v in OmegaConf.to_container(cfg.eval).items() if k != "checkpoint"}
        if seed_base is not None:
            raw["seed_base"] = seed_base
            assert (got.trial_seed >= seed_base).all()
        single = evaluate_policy(tiny_checkpoint, tmp_path / "single" / part, eval_config_from_mapping(raw, world=world),
                                 world, RunInfo("proposed", "lstm", 0))
        want = pd.read_csv(single.out_dir / "trials.csv", keep_default_na=False)
        pd.testing.assert_frame_equal(got[cols], want[cols])  # the mean and the vote of one policy twice are that policy


@pytest.mark.parametrize("ensembles, name, message", [
    ({"proposed-lstm": ["proposed-lstm-s0", "proposed-lstm-s1"]}, "nope", r"^ensemble: 'nope' is not a key of ensembles"),
    ({"proposed-lstm": ["proposed-lstm-s0"]}, None, r"^ensembles\.proposed-lstm: must list at least two distinct runs"),
    ({"proposed-lstm": ["proposed-lstm-s0", "proposed-lstm-s9"]}, None, r"^ensembles\.proposed-lstm: proposed-lstm-s9 not among runs"),
    ({"mixed": ["proposed-lstm-s0", "conventional-lstm-s0"]}, None, r"^ensembles\.mixed: members of one method and model only"),
])
def test_bad_ensemble_configs_name_the_key_before_any_trial_runs(tmp_path, conf, ensembles, name, message):
    from movgrasp.ensemble import ensemble_from_config

    runs = {"proposed-lstm-s0": {"method": "proposed", "model": "lstm", "seed": 0},
            "proposed-lstm-s1": {"method": "proposed", "model": "lstm", "seed": 1},
            "conventional-lstm-s0": {"method": "conventional", "model": "lstm", "seed": 0}}
    cfg = _stage_config(tmp_path, conf, _checkpoint(tmp_path / "m.ckpt", seed=0), ensembles, runs)
    if name is not None:
        cfg.ensemble = name
    with pytest.raises(ConfigError, match=message):
        ensemble_from_config(cfg)
    assert not (tmp_path / "results").exists()


def test_a_member_without_its_validated_checkpoint_is_refused(tmp_path, conf):
    from movgrasp.ensemble import ensemble_from_config

    cfg = _stage_config(tmp_path, conf, _checkpoint(tmp_path / "m.ckpt", seed=0),
                        {"proposed-lstm": ["proposed-lstm-s0", "proposed-lstm-s1"]})
    (tmp_path / "models" / "proposed-lstm-s1" / "validated.ckpt").unlink()
    with pytest.raises(CheckpointError, match=r"proposed-lstm-s1/validated\.ckpt: checkpoint not found"):
        ensemble_from_config(cfg)
    assert not (tmp_path / "results").exists()
