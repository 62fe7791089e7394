"""The ``validate`` stage: every candidate checkpoint of a run closed loop, the best kept as validated.ckpt."""

import shutil

import pandas as pd
import pytest
from test_stage import _cfg

from movgrasp.errors import ConfigError
from movgrasp.models.checkpoint import checkpoint_file
from movgrasp.rollout.checkpoint_choice import candidate_checkpoints, choose
from movgrasp.stage import run_stage
from movgrasp.validate import validate_from_config


def _run_folder(tmp_path, tiny_checkpoint):
    """A run folder as the train stage leaves it: best, last (5 epochs) and saved epochs 1..5."""
    run_dir = tmp_path / "models" / "proposed-lstm-s0"
    (run_dir / "epochs").mkdir(parents=True)
    for name in ("best", "last", *(f"epoch-{n:04d}" for n in range(1, 6))):
        shutil.copy(tiny_checkpoint, checkpoint_file(run_dir, name))
    return run_dir


def _validation_cfg(tmp_path, **validation):
    cfg = _cfg(tmp_path)
    cfg.validation = {"seed_base": 200000, "trials": 1, "from_fraction": 0.6, **validation}
    return cfg


def test_candidates_are_best_the_late_saved_epochs_and_last(tmp_path, tiny_checkpoint):
    run_dir = _run_folder(tmp_path, tiny_checkpoint)
    assert candidate_checkpoints(run_dir, 0.6) == ["best", "epoch-0003", "epoch-0004", "last"]
    assert candidate_checkpoints(run_dir, 1.0) == ["best", "last"]  # epoch-0005 is last itself
    assert candidate_checkpoints(run_dir, 0.0) == ["best", *(f"epoch-{n:04d}" for n in range(1, 5)), "last"]


def test_the_most_successful_candidate_is_chosen_ties_to_the_earlier():
    scores = pd.DataFrame({"checkpoint": ["best", "epoch-0600", "epoch-0700", "last"], "epochs": [640, 600, 700, 1000],
                           "successes": [30, 41, 41, 12], "trials": [80] * 4})
    assert list(choose(scores)["chosen"]) == [False, True, False, False]
    scores["successes"] = [41, 41, 41, 41]
    assert list(choose(scores)["chosen"]) == [True, False, False, False]  # nothing beats best: the paper's choice stays


@pytest.mark.slow
def test_stage_scores_every_candidate_and_copies_the_chosen_one(tmp_path, tiny_checkpoint):
    run_dir = _run_folder(tmp_path, tiny_checkpoint)
    result = validate_from_config(_validation_cfg(tmp_path))
    out = tmp_path / "results" / "validation" / "proposed-lstm-s0"
    scores = pd.read_csv(out / "checkpoints.csv")
    assert list(scores["checkpoint"]) == ["best", "epoch-0003", "epoch-0004", "last"]
    assert list(scores["epochs"]) == [5, 3, 4, 5] and (scores["trials"] == 1).all() and scores["chosen"].sum() == 1
    chosen = result["checkpoint"]
    assert chosen == scores.loc[scores["chosen"], "checkpoint"].item()
    assert checkpoint_file(run_dir, "validated").read_bytes() == checkpoint_file(run_dir, chosen).read_bytes()
    trials = pd.read_csv(out / "trials.csv")
    assert trials.equals(pd.read_csv(out / "candidates" / chosen / "trials.csv"))
    assert (trials["trial_seed"] >= 200000).all()  # never a Table I trial (100000+)
    assert {p.name for p in (out / "candidates").iterdir()} == set(scores["checkpoint"])


@pytest.mark.parametrize("change, key", [({"trials": 0}, "validation.trials"), ({"from_fraction": 1.5}, "validation.from_fraction"),
                                         ({"seed_base": -1}, "validation.seed_base"), ({"trial": 2}, "validation: unknown keys ['trial']"),
                                         ({"trials": 1.5}, "validation.trials")])
def test_bad_validation_settings_are_one_line_errors(tmp_path, capsys, change, key):
    with pytest.raises(SystemExit) as exc:
        run_stage("validate", lambda: validate_from_config(_validation_cfg(tmp_path, **change)))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"movgrasp validate: error: {key}")
    assert not (tmp_path / "results").exists()


def test_a_run_without_checkpoints_is_refused_naming_the_file(tmp_path):
    with pytest.raises(Exception, match=r"proposed-lstm-s0/best.ckpt: missing; run the train stage first"):
        validate_from_config(_validation_cfg(tmp_path))


def test_checkpoint_names():
    assert checkpoint_file("m", "epoch-0700").as_posix() == "m/epochs/epoch-0700.ckpt"
    assert checkpoint_file("m", "validated").as_posix() == "m/validated.ckpt"
    for bad in ("epoch-7", "newest", "../best", 3):
        with pytest.raises(ConfigError, match="eval.checkpoint"):
            checkpoint_file("m", bad)
