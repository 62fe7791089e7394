"""Imitation fidelity tables: replay ceiling, training-condition success, attention per run."""

import json
import math

import pandas as pd

from movgrasp.analysis.fidelity import (
    TRAINING_CONDITIONS, fidelity_markdown, replay_summary, run_training_metrics, training_condition_table,
)

from .synthetic import trial_rows


def test_training_conditions_count_taught_lanes_at_the_augmented_speeds_only():
    # Success only at lane A under fixed-75; everything else fails.
    rows = pd.DataFrame(trial_rows("proposed", "lstm", 0, lambda c, l: 1.0 if (c, l) == ("fixed-75", "A") else 0.0))
    table = training_condition_table(rows, "table1", ["A", "C", "E"]).iloc[0]
    assert table["run"] == "proposed-lstm-s0"
    assert (table["fixed-75_successes"], table["fixed-75_trials"]) == (4, 12)
    assert (table["fixed-50_successes"], table["fixed-50_trials"]) == (0, 12)
    assert (table["successes"], table["trials"]) == (4, 12 * len(TRAINING_CONDITIONS))
    assert training_condition_table(rows.iloc[0:0], "table1", ["A"]).empty


def test_replay_summary_and_markdown(tmp_path):
    replay = pd.DataFrame([{"dataset": "proposed", "speed_ratio": r, "seed_kind": k, "success": int(i % 3 != 0)}
                           for i, (r, k) in enumerate([(1.0, "teaching"), (1.0, "fresh"), (2.0, "fresh")] * 3)])
    summary = replay_summary(replay)
    assert summary.set_index(["speed_ratio", "seed_kind"]).loc[(1.0, "teaching"), "trials"] == 3
    assert int(summary["successes"].sum()) == int(replay["success"].sum())
    run = tmp_path / "models" / "proposed-lstm-s0"
    run.mkdir(parents=True)
    (run / "metrics.json").write_text(json.dumps({"best_val_loss": 0.002, "val_free_loss": 0.03, "attention": {
        "object_x_r2": 0.97, "min_tracking_keypoints": 2, "mean_object_sensitivity_rad": 0.31}}))
    training = run_training_metrics(tmp_path / "models", ["proposed-lstm-s0", "proposed-lstm-s9"])
    assert training.iloc[0]["object_x_r2"] == 0.97 and math.isnan(training.iloc[1]["object_x_r2"])
    md = fidelity_markdown(summary, training_condition_table(pd.DataFrame(columns=["task", "lane", "condition", "method",
                                                                                   "model", "seed", "success"]),
                                                             "table1", ["A"]), training)
    assert "| proposed | 1 | teaching | 0/3 (0 %) |" in md and "| proposed | 1 | fresh | 3/3 (100 %) |" in md
    assert "| proposed-lstm-s0 | 0.97 | 2 | 0.310 | 0.0020 | 0.0300 |" in md
    assert "| proposed-lstm-s9 | – | – | – | – | – |" in md
    assert "(no replay" in fidelity_markdown(replay_summary(pd.DataFrame()), training_condition_table(
        pd.DataFrame(trial_rows("proposed", "lstm", 0, lambda c, l: 1.0)), "table1", ["A"]), training)
