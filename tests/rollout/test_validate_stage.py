"""The ``validate`` stage: every candidate checkpoint of a run closed loop, the best kept as validated.ckpt."""

import dataclasses
import json
import shutil

import pandas as pd
import pytest
from test_seed_ensemble import _checkpoint
from test_stage import _cfg

from movgrasp.errors import CheckpointError, ConfigError
from movgrasp.models.checkpoint import checkpoint_file, load_checkpoint, save_with_chunk_decay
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
    scores = pd.DataFrame({"checkpoint": ["best", "epoch-0600", "epoch-0700", "last"], "chunk_decay": [0.0] * 4,
                           "epochs": [640, 600, 700, 1000], "successes": [30, 41, 41, 12], "trials": [80] * 4})
    assert list(choose(scores)["chosen"]) == [False, True, False, False]
    scores["successes"] = [41, 41, 41, 41]
    assert list(choose(scores)["chosen"]) == [True, False, False, False]  # nothing beats best: the paper's choice stays


def test_the_decays_are_chosen_among_the_chosen_checkpoint_and_its_copies_only():
    rows = pd.DataFrame({"checkpoint": ["best", "epoch-0700", "last", "epoch-0700", "epoch-0700"],
                         "chunk_decay": [0.0, 0.0, 0.0, -0.25, -0.5], "epochs": [640, 700, 1000, 700, 700],
                         "successes": [60, 66, 70, 68, 68], "trials": [80] * 5})
    assert list(choose(rows, among=[1, 3, 4])["chosen"]) == [False, False, False, True, False]  # -0.25 first of the tie
    rows["successes"] = [60, 68, 70, 68, 67]
    assert list(choose(rows, among=[1, 3, 4])["chosen"]) == [False, True, False, False, False]  # a tie keeps the trained value


def test_a_copy_at_another_decay_changes_chunk_decay_only_and_unchunked_ones_are_refused(tmp_path):
    src = _checkpoint(tmp_path / "a.ckpt", seed=1)
    copy = save_with_chunk_decay(src, tmp_path / "b" / "c.ckpt", -0.25)
    before = load_checkpoint(src)
    assert copy.model_config.chunk_decay == -0.25 and before.model_config.chunk_decay == 0.0
    assert copy.model_config == dataclasses.replace(before.model_config, chunk_decay=-0.25)
    plain = _checkpoint(tmp_path / "plain.ckpt", seed=1, chunk=1)
    with pytest.raises(CheckpointError, match=r"plain\.ckpt: chunk is 1; chunk_decay acts with chunk > 1 only"):
        save_with_chunk_decay(plain, tmp_path / "d.ckpt", -0.25)
    assert not (tmp_path / "d.ckpt").exists()


@pytest.mark.slow
def test_stage_scores_every_candidate_and_copies_the_chosen_one(tmp_path, tiny_checkpoint):
    run_dir = _run_folder(tmp_path, tiny_checkpoint)
    result = validate_from_config(_validation_cfg(tmp_path))
    out = tmp_path / "results" / "validation" / "proposed-lstm-s0"
    scores = pd.read_csv(out / "checkpoints.csv")
    assert list(scores["checkpoint"]) == ["best", "epoch-0003", "epoch-0004", "last"]
    assert list(scores["epochs"]) == [5, 3, 4, 5] and (scores["trials"] == 1).all() and scores["chosen"].sum() == 1
    assert (scores["chunk_decay"] == 0.0).all()  # an unchunked run: no run-time decay to choose
    chosen = result["checkpoint"]
    assert chosen == scores.loc[scores["chosen"], "checkpoint"].item()
    assert checkpoint_file(run_dir, "validated").read_bytes() == checkpoint_file(run_dir, chosen).read_bytes()
    trials = pd.read_csv(out / "trials.csv")
    assert trials.equals(pd.read_csv(out / "candidates" / chosen / "trials.csv"))
    assert (trials["trial_seed"] >= 200000).all()  # never a Table I trial (100000+)
    assert {p.name for p in (out / "candidates").iterdir()} == set(scores["checkpoint"])


@pytest.mark.slow  # a tiny chunked policy: 2 candidates + 2 decays x 1 episode in the twin
def test_a_chunked_run_also_scores_its_chosen_checkpoint_at_each_decay(tmp_path):
    run_dir = tmp_path / "models" / "proposed-tdnn-s1"
    (run_dir / "epochs").mkdir(parents=True)
    for name in ("best", "last"):
        _checkpoint(checkpoint_file(run_dir, name), seed=1)
    cfg = _validation_cfg(tmp_path, from_fraction=1.0, chunk_decays=[-0.25, -0.5])
    cfg.model, cfg.seed, cfg.models = "tdnn", 1, {"lstm": {}, "tdnn": {}}
    result = validate_from_config(cfg)
    out = tmp_path / "results" / "validation" / "proposed-tdnn-s1"
    scores = pd.read_csv(out / "checkpoints.csv")
    chosen = result["checkpoint"]
    assert list(scores["checkpoint"]) == ["best", "last", chosen, chosen]
    assert list(scores["chunk_decay"]) == [0.0, 0.0, -0.25, -0.5] and scores["chosen"].sum() == 1
    row = scores[scores["chosen"]].iloc[0]
    assert row["checkpoint"] == chosen and row["chunk_decay"] == result["chunk_decay"]
    assert load_checkpoint(checkpoint_file(run_dir, "validated")).model_config.chunk_decay == result["chunk_decay"]
    folders = {p.name for p in (out / "candidates").iterdir()}
    assert folders == {"best", "last", f"{chosen}-decay-0.25", f"{chosen}-decay-0.5"}
    for decay in ("-0.25", "-0.5"):  # each copy ran the same validation trials as the candidates
        copy = out / "candidates" / f"{chosen}-decay{decay}"
        assert load_checkpoint(copy / "models" / "proposed-tdnn-s1" / "validated.ckpt").model_config.chunk_decay == float(decay)
        assert pd.read_csv(copy / "trials.csv")["trial_seed"].tolist() == pd.read_csv(out / "candidates" / "best" / "trials.csv")["trial_seed"].tolist()
    assert json.loads((out / "metrics.json").read_text())["chunk_decay"] == result["chunk_decay"]


@pytest.mark.parametrize("change, key", [({"trials": 0}, "validation.trials"), ({"from_fraction": 1.5}, "validation.from_fraction"),
                                         ({"seed_base": -1}, "validation.seed_base"), ({"trial": 2}, "validation: unknown keys ['trial']"),
                                         ({"trials": 1.5}, "validation.trials"),
                                         ({"chunk_decays": [-0.5, -0.5]}, "validation.chunk_decays")])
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
