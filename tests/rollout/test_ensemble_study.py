"""studies/ensemble.py: several checkpoints stepped together as one policy, on the evaluation's trials."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
import yaml

from movgrasp.models import EncoderConfig, JointNormalizer, ModelConfig, Policy, build_model, save_checkpoint
from movgrasp.models.checkpoint import checkpoint_meta
from movgrasp.models.networks import GripperConfig

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("ensemble_study", ROOT / "studies" / "ensemble.py")
study = importlib.util.module_from_spec(spec)
spec.loader.exec_module(study)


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
    plain = study.combine(commands, None)
    np.testing.assert_allclose(plain, commands.mean(0))
    voted = study.combine(commands, np.array([[True], [False], [True]]))
    np.testing.assert_allclose(voted[:, :4], commands.mean(0)[:, :4])
    assert voted[0, -1] == np.float32(-0.01)  # two of three closed
    voted = study.combine(commands, np.array([[True], [False], [False]]))
    assert voted[0, -1] == np.float32(0.02)  # one of three closed: open
    two = study.combine(commands[:2], np.array([[True], [False]]))
    assert two[0, -1] == np.float32(0.02)  # a tie stays open: more than half must close


@pytest.mark.parametrize("gripper", ["continuous", "hysteresis"])
def test_the_ensemble_sends_the_combination_of_its_members_stepped_alone(tmp_path, gripper):
    paths = [_checkpoint(tmp_path / f"m{k}.ckpt", seed=k, gripper=gripper) for k in range(3)]
    ensemble = study.EnsemblePolicy(paths)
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
        np.testing.assert_array_equal(got, study.combine(commands, closed))
        assert got.shape == (2, 5) and got.dtype == np.float32


def test_members_of_another_kind_or_too_few_are_refused(tmp_path):
    tdnn = _checkpoint(tmp_path / "a.ckpt", seed=0)
    lstm = _checkpoint(tmp_path / "b.ckpt", seed=1, kind="lstm")
    with pytest.raises(ValueError, match=r"^--checkpoint .*b\.ckpt: model 'lstm', the first member's is 'tdnn'$"):
        study.EnsemblePolicy([tdnn, lstm])
    with pytest.raises(ValueError, match="at least two members"):
        study.EnsemblePolicy([tdnn])
    with pytest.raises(SystemExit, match=r"^ensemble: --checkpoint .*missing\.ckpt: no such file$"):
        study.main(["--checkpoint", str(tdnn), "--checkpoint", str(tmp_path / "missing.ckpt"),
                    "--params", str(_params(tmp_path / "p.yaml", {})), "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()


def _params(path: Path, eval_conf: dict) -> Path:
    path.write_text(yaml.safe_dump({"eval": eval_conf, "world": {}, "models": {"lstm": {}, "tdnn": {}}}))
    return path


@pytest.mark.slow  # the tiny trained policy, and 2 x 4 episodes in the twin
def test_an_ensemble_of_one_policy_twice_grasps_as_that_policy(tiny_checkpoint, conf, tmp_path, world):
    from movgrasp.rollout.eval_config import RunInfo, eval_config_from_mapping
    from movgrasp.rollout.evaluation import evaluate_policy

    conf = dict(conf, workers=0, record_images=False, run_tasks=["table1"])
    conf["tasks"] = dict(conf["tasks"], table1=dict(conf["tasks"]["table1"], conditions=["fixed-75", "step-50-100"],
                                                    lanes=["C", "D"], trials=1, episode_steps=60))
    cfg = eval_config_from_mapping({k: v for k, v in conf.items() if k != "checkpoint"}, world=world)
    single = evaluate_policy(tiny_checkpoint, tmp_path / "single", cfg, world, RunInfo("proposed", "lstm", 0))
    params = _params(tmp_path / "params.yaml", conf)
    study.main(["--checkpoint", str(tiny_checkpoint), "--checkpoint", str(tiny_checkpoint), "--params", str(params),
                "--member", f"alone={single.out_dir / 'trials.csv'}", "--out", str(tmp_path / "ens")])
    got = pd.read_csv(tmp_path / "ens" / "results" / "proposed-lstm-ensemble" / "trials.csv", keep_default_na=False)
    want = pd.read_csv(single.out_dir / "trials.csv", keep_default_na=False)
    assert (got.seed == study.ENSEMBLE_SEED).all() and len(got) == 4
    cols = ["condition", "lane", "trial_seed", "success", "failure", "grasp_time", "episode_time"]
    pd.testing.assert_frame_equal(got[cols], want[cols])
    table = pd.read_csv(tmp_path / "ens" / "ensemble.csv")
    assert (table.ensemble == table.alone).all() and table.trials.sum() == 4
    assert (tmp_path / "ens" / "ensemble.png").stat().st_size > 0
    assert "| all | | 4 |" in (tmp_path / "ens" / "ensemble.md").read_text()


def test_a_member_that_lacks_a_trial_is_refused():
    ensemble = pd.DataFrame({"task": ["table1"] * 2, "condition": ["fixed-50"] * 2, "lane": ["C", "D"], "trial": [0, 0],
                             "trial_seed": [1, 2], "positions": ["taught", "untaught"], "success": [1, 0],
                             "failure": ["", "late"]})
    member = ensemble.iloc[:1].assign(success=0)
    with pytest.raises(ValueError, match=r"^--member m: no trial fixed-50 lane D trial 0 \(trial seed 2\)"):
        study.compare(ensemble, [("m", member)])
    table = study.compare(ensemble, [("up-s0", pd.concat([member, ensemble.iloc[1:]]))])
    assert table[["condition", "positions", "trials", "ensemble", "up-s0"]].values.tolist() == [
        ["fixed-50", "taught", 1, 1, 0], ["fixed-50", "untaught", 1, 0, 0]]
    text = study.markdown(table, ["up-s0"], {"late": 1, "knocked": 0})
    assert "| fixed-50 | untaught | 1 | 0 | 0 |" in text and "| all | | 2 | 1 | 0 |" in text
    assert text.endswith("The ensemble's failures: late 1.\n")


def test_a_member_without_the_ensembles_trials_is_refused_before_any_trial_runs(tmp_path, conf):
    paths = [_checkpoint(tmp_path / f"m{k}.ckpt", seed=k) for k in range(2)]
    conf = dict(conf, workers=0, record_images=False)
    conf["tasks"] = dict(conf["tasks"], table1=dict(conf["tasks"]["table1"], conditions=["fixed-50"], lanes=["C", "D"]))
    member = tmp_path / "member.csv"
    pd.DataFrame({"task": ["table1"], "condition": ["fixed-50"], "lane": ["C"], "trial": [0], "trial_seed": [0],
                  "success": [1]}).to_csv(member, index=False)
    args = ["--checkpoint", str(paths[0]), "--checkpoint", str(paths[1]), "--params", str(_params(tmp_path / "p.yaml", conf)),
            "--trials", "1", "--member", f"m={member}", "--out", str(tmp_path / "out")]
    with pytest.raises(SystemExit, match=r"^ensemble: --member m: no trial fixed-50 lane C trial 0 \(trial seed \d+\)"):
        study.main(args)
    with pytest.raises(SystemExit, match=r"^ensemble: --tasks disturbance: the comparison is of Table I cells"):
        study.main([*args[:-2], "--tasks", "disturbance", "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()
