"""Bad files through the real stage command lines: raw logs, checkpoints, trials tables.

Exit status 2, one stderr line naming the file (and key), no downstream file written;
a checkpoint carrying a pickled callable is refused without running it.
"""

from __future__ import annotations

import pathlib

import numpy as np
import torch

from faultkit import (
    assert_one_line_error,
    make_episode,
    run_stage_cli,
    scratch_paths,
    snapshot,
    write_checkpoint,
    write_raw,
)

RUN = ("method=proposed", "model=lstm", "seed=0")


def _run(tmp_path, stage, *overrides):
    before = snapshot(tmp_path)
    done = run_stage_cli(stage, tmp_path, *scratch_paths(tmp_path), *overrides)
    return done, before


# --------------------------------------------------------------------------- raw logs -> augment


def test_augment_truncated_raw_log(tmp_path):
    logs = write_raw(tmp_path / "raw")
    bad = logs[1]
    bad.write_bytes(bad.read_bytes()[: bad.stat().st_size // 2])
    done, before = _run(tmp_path, "augment")
    assert_one_line_error(done, "augment", str(bad))
    assert snapshot(tmp_path) == before


def test_augment_pickled_raw_log(tmp_path):
    logs = write_raw(tmp_path / "raw")
    arrays = {k: getattr(make_episode(40), k) for k in ("images", "joints", "commands", "timestamps")}
    np.savez(logs[0], meta=np.array([{"lane": "A"}], dtype=object), **arrays)
    done, before = _run(tmp_path, "augment")
    assert_one_line_error(done, "augment", str(logs[0]), "'meta'", "pickle")
    assert snapshot(tmp_path) == before


def test_augment_raw_log_with_unknown_lane(tmp_path):
    logs = write_raw(tmp_path / "raw")
    arrays = {k: getattr(make_episode(40), k) for k in ("images", "joints", "commands", "timestamps")}
    np.savez(logs[0], meta=np.array('{"source": "sim", "lane": "Z", "fps": 10}'), **arrays)
    done, before = _run(tmp_path, "augment")
    assert_one_line_error(done, "augment", str(logs[0]), "'meta'", "'lane'")
    assert snapshot(tmp_path) == before


# --------------------------------------------------------------------------- checkpoints -> evaluate


def _best(tmp_path) -> pathlib.Path:
    return tmp_path / "models" / "proposed-lstm-s0" / "best.ckpt"


def test_evaluate_checkpoint_of_another_model(tmp_path):
    write_checkpoint(_best(tmp_path), kind="gru")  # a gru run's file in the lstm run's folder
    done, before = _run(tmp_path, "evaluate", *RUN)
    assert_one_line_error(done, "evaluate", str(_best(tmp_path)), "'movgrasp.name' is 'gru'")
    assert snapshot(tmp_path) == before


def test_evaluate_checkpoint_of_another_method(tmp_path):
    write_checkpoint(_best(tmp_path), kind="lstm", method="conventional")
    done, before = _run(tmp_path, "evaluate", *RUN)
    assert_one_line_error(done, "evaluate", str(_best(tmp_path)), "'movgrasp.method' is 'conventional'")
    assert snapshot(tmp_path) == before


def test_evaluate_truncated_checkpoint(tmp_path):
    path = write_checkpoint(_best(tmp_path))
    path.write_bytes(path.read_bytes()[:700])
    done, before = _run(tmp_path, "evaluate", *RUN)
    assert_one_line_error(done, "evaluate", str(path), "not a readable torch checkpoint")
    assert snapshot(tmp_path) == before


class _Touch:
    """Unpickling this calls ``Path.touch(marker)``: proof of execution is a file."""

    def __init__(self, marker: pathlib.Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (self.marker,))


def test_evaluate_checkpoint_with_pickled_callable_is_not_executed(tmp_path):
    marker = tmp_path / "executed"
    path = write_checkpoint(_best(tmp_path))
    data = torch.load(path, weights_only=True)
    data["movgrasp"]["hook"] = _Touch(marker)
    torch.save(data, path)
    # The payload is live: an unsafe load would run it.
    torch.load(path, weights_only=False)
    assert marker.exists()
    marker.unlink()
    done, before = _run(tmp_path, "evaluate", *RUN)
    assert_one_line_error(done, "evaluate", str(path), "refused")
    assert not marker.exists(), "the pickled callable ran"
    assert snapshot(tmp_path) == before


# --------------------------------------------------------------------------- trials -> report


def _report(tmp_path, text: str | bytes):
    trials = tmp_path / "results" / "proposed-lstm-s0" / "trials.csv"
    trials.parent.mkdir(parents=True)
    trials.write_bytes(text if isinstance(text, bytes) else text.encode())
    done, before = _run(tmp_path, "report", "runs=null")
    return done, before, trials


def test_report_empty_trials_file(tmp_path):
    done, before, trials = _report(tmp_path, "")
    assert_one_line_error(done, "report", str(trials), "file is empty")
    assert snapshot(tmp_path) == before


def test_report_trials_file_with_unknown_columns(tmp_path):
    done, before, trials = _report(tmp_path, "run,score\nx,1\n")
    assert_one_line_error(done, "report", str(trials), "unknown column(s) ['run', 'score']")
    assert snapshot(tmp_path) == before


def test_report_trials_file_that_is_not_text(tmp_path):
    done, before, trials = _report(tmp_path, b"PK\x03\x04\xff\xfe\x00binary")
    assert_one_line_error(done, "report", str(trials), "not UTF-8 text")
    assert snapshot(tmp_path) == before


def test_report_trials_file_with_a_bad_row(tmp_path):
    from movgrasp.vocabulary import TRIAL_COLUMNS

    row = ["proposed", "lstm", "0", "table1", "fixed-50", "Z", "taught", "red_cylinder", "0", "100000", "1", "",
           "3.1", "14.0", "sim"]
    done, before, trials = _report(tmp_path, ",".join(TRIAL_COLUMNS) + "\n" + ",".join(row) + "\n")
    assert_one_line_error(done, "report", str(trials), "line 2: column 'lane' has unknown value 'Z'")
    assert snapshot(tmp_path) == before
