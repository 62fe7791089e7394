"""Config defects through the real stage command lines (docs/reliability.md, "Config").

Each case runs ``python -m movgrasp.<stage>`` on the repository's ``conf/`` with every
``paths.*`` inside a scratch folder, and checks: exit status 2, one stderr line
``movgrasp <stage>: error: ...`` that names the key, and no file written anywhere.
"""

from __future__ import annotations

import pytest

from faultkit import assert_one_line_error, run_stage_cli, scratch_paths, snapshot, write_raw


def _refused(tmp_path, stage, overrides, *needles, raw=False):
    if raw:
        write_raw(tmp_path / "raw", slow=3, manual=1, steps=40)
    before = snapshot(tmp_path)
    done = run_stage_cli(stage, tmp_path, *scratch_paths(tmp_path), *overrides)
    line = assert_one_line_error(done, stage, *needles)
    assert snapshot(tmp_path) == before, "a refused stage wrote files"
    return line


def test_unknown_key_augment(tmp_path):
    _refused(tmp_path, "augment", ["+augment.colour=red"], "augment: unknown keys ['colour']")


def test_unknown_key_teach(tmp_path):
    _refused(tmp_path, "teach", ["+teach.colour=red"], "teach: unknown keys ['colour']")


def test_wrong_type_augment_length(tmp_path):
    _refused(tmp_path, "augment", ["augment.length=abc"], "augment.length", "'abc'")


@pytest.mark.slow  # imports torch and Lightning (~5 s)
def test_wrong_type_train_max_epochs(tmp_path):
    _refused(tmp_path, "train", ["train.max_epochs=ten"], "train.max_epochs", "'ten'")


def test_wrong_type_eval_batch_size(tmp_path):
    _refused(tmp_path, "evaluate", ["eval.batch_size=many"], "eval.batch_size", "'many'")


def test_speed_ratio_below_one(tmp_path):
    _refused(tmp_path, "augment", ["augment.proposed.speed_ratios=[0.5,1.0]"],
             "augment.proposed.speed_ratios", "0.5 < 1")


def test_delay_pushes_past_the_length(tmp_path):
    _refused(tmp_path, "augment",
             ["augment.length=40", "augment.crop_delayed_tail=false", "augment.proposed.delay_steps=[0,40]"],
             "augment.length: target length 40 is shorter than a sequence of 80 steps", "delay 40", raw=True)


def test_delay_trims_the_whole_sequence(tmp_path):
    _refused(tmp_path, "augment", ["augment.length=40", "augment.proposed.delay_steps=[0,-40]"],
             "augment.proposed.delay_steps: delay -40 trims 40 steps from a sequence of 40", raw=True)


@pytest.mark.slow  # imports torch and Lightning (~5 s)
def test_unknown_model(tmp_path):
    _refused(tmp_path, "train", ["model=transformer"], "model: 'transformer' is not in models")


def test_unknown_task(tmp_path):
    _refused(tmp_path, "evaluate", ["eval.run_tasks=[juggling]"], "eval.run_tasks", "'juggling'")


def test_unknown_lane_evaluate(tmp_path):
    _refused(tmp_path, "evaluate", ["eval.tasks.table1.lanes=[Z]"], "eval.tasks.table1.lanes", "'Z'")


def test_unknown_lane_teach(tmp_path):
    _refused(tmp_path, "teach", ["teach.slow_lanes=[Z]"], "teach.slow_lanes", "'Z'")


def test_unknown_object_evaluate(tmp_path):
    _refused(tmp_path, "evaluate", ["eval.tasks.table1.objects=[green_pear]"], "eval.tasks.table1.objects",
             "'green_pear'")


def test_unknown_object_teach(tmp_path):
    _refused(tmp_path, "teach", ["teach.object=green_pear"], "teach.object", "'green_pear'")


def test_report_value_out_of_range(tmp_path):
    _refused(tmp_path, "report", ["report.tables.confidence=2"], "report.tables.confidence")
