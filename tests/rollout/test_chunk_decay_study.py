"""studies/chunk_decay.py: one chunked checkpoint at several run-time ensemble weights, validation beside Table I."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pandas as pd
import pytest
import torch
import yaml

from test_seed_ensemble import _checkpoint  # the test file beside this one (pytest puts its folder on sys.path)

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("chunk_decay_study", ROOT / "studies" / "chunk_decay.py")
study = importlib.util.module_from_spec(spec)
spec.loader.exec_module(study)


def _params(path: Path, conf: dict, validation: dict | None = None) -> Path:
    validation = {"seed_base": 200000, "trials": 1} if validation is None else validation
    path.write_text(yaml.safe_dump({"eval": conf, "validation": validation, "world": {}, "models": {"lstm": {}, "tdnn": {}}}))
    return path


def test_the_copy_changes_chunk_decay_only(tmp_path):
    from movgrasp.models.checkpoint import load_checkpoint

    src = _checkpoint(tmp_path / "a.ckpt", seed=3)
    run, dst = study.copy_with_decay(src, tmp_path / "models", -0.5)
    assert run == "proposed-tdnn-s3" and dst == tmp_path / "models" / run / "validated.ckpt"
    before, after = torch.load(src, weights_only=True), torch.load(dst, weights_only=True)
    assert before["state_dict"].keys() == after["state_dict"].keys()
    assert all(torch.equal(before["state_dict"][k], after["state_dict"][k]) for k in before["state_dict"])
    old, new = (json.loads(d["movgrasp"]["model_config"]) for d in (before, after))
    assert new.pop("chunk_decay") == -0.5 and {k: v for k, v in old.items() if k != "chunk_decay"} == new
    assert load_checkpoint(dst).model_config.chunk_decay == -0.5
    assert _same({k: v for k, v in before["movgrasp"].items() if k != "model_config"},
                 {k: v for k, v in after["movgrasp"].items() if k != "model_config"})


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and torch.equal(a, b)
    return a == b


def test_bad_input_is_refused_before_anything_is_written(tmp_path, conf):
    plain = _checkpoint(tmp_path / "plain.ckpt", seed=0, chunk=1)
    chunked = _checkpoint(tmp_path / "chunked.ckpt", seed=0)
    params = _params(tmp_path / "p.yaml", dict(conf, workers=0))
    out = tmp_path / "out"
    cases = [
        (["--checkpoint", str(plain)], r"^chunk_decay: --checkpoint .*plain\.ckpt: chunk is 1; chunk_decay acts with chunk > 1 only$"),
        (["--checkpoint", str(chunked), "--decays", "0,x"], r"^chunk_decay: --decays '0,x': expected comma-separated numbers"),
        (["--checkpoint", str(chunked), "--decays", "0,0"], r"^chunk_decay: --decays '0,0': expected distinct finite numbers$"),
        (["--checkpoint", str(chunked), "--checkpoint", str(chunked)], r"two checkpoints of one run \(proposed-tdnn-s0\)"),
        (["--checkpoint", str(tmp_path / "none.ckpt")], r"^chunk_decay: --checkpoint .*none\.ckpt: no such file$"),
        ([], r"^chunk_decay: --checkpoint: give at least one$"),
    ]
    for args, message in cases:
        with pytest.raises(SystemExit, match=message):
            study.main([*args, "--params", str(params), "--out", str(out)])
    no_validation = _params(tmp_path / "q.yaml", dict(conf, workers=0), validation={})
    with pytest.raises(SystemExit, match=r"^chunk_decay: --params: validation.seed_base missing \(an integer\)$"):
        study.main(["--checkpoint", str(chunked), "--params", str(no_validation), "--out", str(out)])
    assert not out.exists()


def test_validation_chooses_the_most_successes_and_a_tie_goes_to_the_first_listed():
    table = pd.DataFrame({"run": ["a", "a", "a", "b", "b"], "decay": [0.0, -0.25, -0.5, 0.0, -0.5],
                          "validation": [5, 7, 7, 6, 6]})
    assert study.choose(table, [0.0, -0.25, -0.5]) == {"a": -0.25, "b": 0.0}
    assert study.choose(table.iloc[3:], [-0.5, 0.0]) == {"b": -0.5}


def test_summarize_counts_cells_and_failures():
    trials = pd.DataFrame({"condition": ["fixed-50", "fixed-50", "random", "random"],
                           "positions": ["taught", "untaught", "taught", "taught"], "success": [1, 0, 1, 1],
                           "failure": ["", "knocked", "", ""]})
    row = study.summarize(trials)
    assert row["successes"] == 3 and row["trials"] == 4 and row["fixed-50"] == 1 and row["random"] == 2
    assert "fixed-68" not in row and row["worst_cell"] == "fixed-50, untaught" and row["worst"] == "0/1"
    assert row["knocked"] == 1 and row["dropped"] == 0


@pytest.mark.slow  # a tiny chunked policy, 2 decays x (2 validation + 2 Table I) episodes in the twin
def test_each_decay_runs_the_validation_and_table1_trials_and_decay_0_matches_the_original(tmp_path, conf, world):
    from movgrasp.rollout.eval_config import RunInfo, eval_config_from_mapping
    from movgrasp.rollout.evaluation import evaluate_policy

    src = _checkpoint(tmp_path / "a.ckpt", seed=1)
    conf = dict(conf, workers=0, record_images=False, run_tasks=["table1"])
    conf["tasks"] = dict(conf["tasks"], table1=dict(conf["tasks"]["table1"], conditions=["fixed-75"], lanes=["C", "D"],
                                                    trials=3, episode_steps=40))
    params = _params(tmp_path / "params.yaml", conf)
    out = tmp_path / "out"
    study.main(["--checkpoint", str(src), "--decays", "0,-0.5", "--params", str(params), "--trials", "1", "--out", str(out)])
    table = pd.read_csv(out / "chunk_decay.csv")
    assert table.decay.tolist() == [0.0, -0.5] and table.run.unique().tolist() == ["proposed-tdnn-s1"]
    assert table.trials.tolist() == [2, 2] and table.validation_trials.tolist() == [2, 2]  # 1 trial x lanes C, D
    assert table.chosen.sum() == 1
    t1 = pd.read_csv(out / "results" / "decay0" / "table1" / "proposed-tdnn-s1" / "trials.csv", keep_default_na=False)
    val = pd.read_csv(out / "results" / "decay0" / "validation" / "proposed-tdnn-s1" / "trials.csv", keep_default_na=False)
    # the validation trials are Table I's cells from validation.seed_base instead of eval.seed_base
    assert (val.trial_seed - 200000).tolist() == (t1.trial_seed - conf["seed_base"]).tolist() and conf["seed_base"] != 200000
    raw = {k: v for k, v in conf.items() if k != "checkpoint"}
    raw["tasks"] = dict(raw["tasks"], table1=dict(raw["tasks"]["table1"], trials=1))
    original = evaluate_policy(src, tmp_path / "orig", eval_config_from_mapping(raw, world=world), world,
                               RunInfo("proposed", "tdnn", 1))
    want = pd.read_csv(original.out_dir / "trials.csv", keep_default_na=False)
    cols = ["condition", "lane", "trial_seed", "success", "failure", "grasp_time", "episode_time"]
    pd.testing.assert_frame_equal(t1[cols], want[cols])  # decay 0 is the trained value: the copy acts as the original
    text = (out / "chunk_decay.md").read_text()
    assert "| proposed-tdnn-s1 | 0" in text and "Chosen by validation: Table I" in text
