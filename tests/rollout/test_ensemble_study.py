"""studies/ensemble.py: several checkpoints stepped together as one policy, on the evaluation's trials."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pandas as pd
import pytest
import yaml

from test_seed_ensemble import _checkpoint  # the test file beside this one (pytest puts its folder on sys.path)

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("ensemble_study", ROOT / "studies" / "ensemble.py")
study = importlib.util.module_from_spec(spec)
spec.loader.exec_module(study)


def test_a_missing_checkpoint_is_refused(tmp_path):
    tdnn = _checkpoint(tmp_path / "a.ckpt", seed=0)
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
    assert (got.seed == -1).all() and len(got) == 4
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


@pytest.mark.parametrize("labels", [["ensemble"], ["s0", "s0"]])
def test_a_member_label_that_would_name_two_columns_is_refused(tmp_path, labels):
    member = tmp_path / "member.csv"
    member.write_text("task\n")
    paths = [_checkpoint(tmp_path / f"m{k}.ckpt", seed=k) for k in range(2)]
    args = ["--checkpoint", str(paths[0]), "--checkpoint", str(paths[1]), "--params", str(_params(tmp_path / "p.yaml", {})),
            "--out", str(tmp_path / "out")]
    for label in labels:
        args += ["--member", f"{label}={member}"]
    with pytest.raises(SystemExit, match=rf"^ensemble: --member '{labels[-1]}=.*': the label '{labels[-1]}' is taken"):
        study.main(args)
    assert not (tmp_path / "out").exists()
