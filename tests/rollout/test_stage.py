"""The ``evaluate`` stage body on a hand-built config (the composed one holds the same keys)."""

import shutil

import pytest
from omegaconf import OmegaConf
from test_evaluate import small_conf

from movgrasp.evaluate import evaluate_from_config
from movgrasp.stage import run_stage


def _cfg(tmp_path, **eval_changes):
    raw = small_conf(**eval_changes)
    raw["checkpoint"] = "best"
    raw["run_tasks"] = ["table1"]
    raw["tasks"]["table1"].update(conditions=["fixed-50"], lanes=["C"], trials=1, episode_steps=20)
    return OmegaConf.create({
        "method": "proposed", "model": "lstm", "seed": 0, "eval": raw, "world": {},
        "paths": {"models": str(tmp_path / "models"), "results": str(tmp_path / "results")},
    })


def _one_line_error(capsys, cfg):
    with pytest.raises(SystemExit) as exc:
        run_stage("evaluate", lambda: evaluate_from_config(cfg))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("movgrasp evaluate: error: ")
    return err[0]


def test_missing_checkpoint_is_a_one_line_error(tmp_path, capsys):
    line = _one_line_error(capsys, _cfg(tmp_path))
    assert "proposed-lstm-s0/best.ckpt: checkpoint not found" in line
    assert not (tmp_path / "results" / "proposed-lstm-s0" / "trials.csv").exists()


def test_zero_trials_is_a_one_line_error(tmp_path, capsys):
    cfg = _cfg(tmp_path)
    cfg.eval.tasks.table1.trials = 0
    assert "eval.tasks.table1.trials" in _one_line_error(capsys, cfg)


def test_unknown_checkpoint_choice_is_refused(tmp_path, capsys):
    cfg = _cfg(tmp_path)
    cfg.eval.checkpoint = "newest"
    assert "eval.checkpoint: 'newest'" in _one_line_error(capsys, cfg)


@pytest.mark.slow
def test_stage_evaluates_the_train_stages_run_folder(tmp_path, tiny_checkpoint):
    run_dir = tmp_path / "models" / "proposed-lstm-s0"
    run_dir.mkdir(parents=True)
    shutil.copy(tiny_checkpoint, run_dir / "best.ckpt")
    metrics = evaluate_from_config(_cfg(tmp_path))
    out = tmp_path / "results" / "proposed-lstm-s0"
    assert (out / "trials.csv").is_file() and (out / "metrics.json").is_file()
    assert metrics["overall"]["trials"] == 1 and metrics["run"] == "proposed-lstm-s0"
