import math

import pandas as pd
import pytest

from movgrasp.analysis.tables import (
    TABLE1_COLUMNS,
    TableConfig,
    build_robustness,
    build_table1,
    build_table1_per_seed,
    table1_latex,
    table1_markdown,
)
from movgrasp.analysis.trials import read_trials, read_trials_files
from movgrasp.errors import DataFormatError, UpstreamMissingError
from movgrasp.vocabulary import TRIAL_COLUMNS

from .synthetic import trial_rows, write_trials


def _proposed(condition, lane):
    return 0.5 if (condition == "fixed-100" and lane == "B") else 1.0


def _conventional(condition, lane):
    return 1.0 if lane in "ACE" else 0.0


@pytest.fixture
def trials(tmp_path):
    a = write_trials(tmp_path / "proposed-lstm-s0" / "trials.csv", trial_rows("proposed", "lstm", 0, _proposed))
    b = write_trials(tmp_path / "proposed-lstm-s1" / "trials.csv", trial_rows("proposed", "lstm", 1, lambda c, l: 1.0))
    c = write_trials(tmp_path / "conventional-lstm-s0" / "trials.csv", trial_rows("conventional", "lstm", 0, _conventional))
    d = write_trials(tmp_path / "proposed-gru-s0" / "trials.csv",
                     trial_rows("proposed", "gru", 0, lambda c, l: 0.25, conditions=("fixed-50",), lanes=("C",)))
    return read_trials_files([a, b, c, d])


def test_table1_cells(trials):
    table = build_table1(trials, TableConfig())
    assert list(table.columns) == list(TABLE1_COLUMNS)
    assert list(dict.fromkeys(table["row"])) == ["a", "b", "c", "d", "e"]
    cell = table[(table["row"] == "d") & (table["condition"] == "fixed-100")].iloc[0]
    # Seeds pooled: lane B 2/4 (s0) + 4/4 (s1), lane D 4/4 + 4/4 -> 14/16.
    assert (cell["method"], cell["model"], cell["positions"]) == ("proposed", "lstm", "untaught")
    assert (cell["successes"], cell["trials"]) == (14, 16)
    assert cell["success_rate"] == pytest.approx(14 / 16)
    assert cell["ci_low"] < 14 / 16 < cell["ci_high"]
    assert cell["paper_success_rate"] == 1.0
    taught = table[(table["row"] == "c")]
    assert (taught["successes"] == 24).all() and (taught["trials"] == 24).all()
    b = table[table["row"] == "b"]
    assert (b["success_rate"] == 0).all() and (b["paper_success_rate"] == 0).all()
    a = table[table["row"] == "a"].set_index("condition")
    assert a.loc["step-100-50", "paper_success_rate"] == 0.8 and a.loc["fixed-50", "paper_success_rate"] == 1.0
    gru = table[table["row"] == "e"].set_index("condition")
    assert (gru.loc["fixed-50", "successes"], gru.loc["fixed-50", "trials"]) == (1, 4)
    assert gru.loc["fixed-68", "trials"] == 0 and math.isnan(gru.loc["fixed-68", "success_rate"])
    assert gru["paper_success_rate"].isna().all()


def test_table1_renderings(trials):
    cfg = TableConfig()
    table = build_table1(trials, cfg)
    md = table1_markdown(table, cfg)
    assert "| (d) Proposed w/ untaught position (lstm) |" in md
    assert "88 [64–97]" in md  # 14/16
    assert "*paper (a) Conventional w/ taught position*" in md and "*80*" in md
    tex = table1_latex(table, cfg)
    assert "\\begin{tabular}{l||ccccc||ccc}" in tex and "50 to 100" in tex
    assert tex.count("\\\\") == 2 + 5 + 4


def test_per_seed_minimum(trials):
    per_seed = build_table1_per_seed(trials, TableConfig())
    row = per_seed[(per_seed["method"] == "proposed") & (per_seed["model"] == "lstm") & (per_seed["seed"] == 0)
                   & (per_seed["positions"] == "untaught")].iloc[0]
    assert row["worst_condition"] == "fixed-100"
    assert (row["successes"], row["trials"]) == (6, 8)
    assert row["mean_success_rate"] == pytest.approx((7 + 6 / 8) / 8)


def test_robustness_shares(tmp_path):
    rows = trial_rows("proposed", "lstm", 0, lambda c, l: 0.5, trials_per_cell=6, task="rolling-ball",
                      conditions=("fixed-50",), lanes=("C",), obj="red_ball",
                      failure=lambda c, l, k: "early" if k == 3 else "late")
    rows += trial_rows("proposed", "lstm", 0, lambda c, l: 0.0, trials_per_cell=2, task="untaught-objects",
                       conditions=("fixed-88",), lanes=("C",), obj="silver_can", failure="no_reach")
    trials = read_trials(write_trials(tmp_path / "trials.csv", rows))
    frame = build_robustness(trials, TableConfig())
    ball = frame[frame["task"] == "rolling-ball"].iloc[0]
    assert (ball["successes"], ball["trials"]) == (3, 6)
    assert ball["share_early"] == pytest.approx(1 / 6) and ball["share_late"] == pytest.approx(2 / 6)
    assert ball["paper_success_rate"] == pytest.approx(5 / 6)
    can = frame[frame["task"] == "untaught-objects"].iloc[0]
    assert can["share_no_reach"] == 1.0 and "no reach" in can["paper_note"]
    assert list(frame["task"]) == ["untaught-objects", "rolling-ball"]


def _rows():
    return trial_rows("proposed", "lstm", 0, lambda c, l: 1.0, trials_per_cell=1, conditions=("fixed-50",), lanes=("A",))


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda f: f.assign(extra=1), "unknown column"),
        (lambda f: f.drop(columns="backend"), "missing column"),
        (lambda f: f.assign(task="juggling"), "unknown value 'juggling'"),
        (lambda f: f.assign(condition="fixed-200"), "not one of Table I"),
        (lambda f: f.assign(condition="warp"), "column 'condition'"),
        (lambda f: f.assign(failure="tired"), "column 'failure'"),
        (lambda f: f.assign(success=2), "column 'success'"),
        (lambda f: f.assign(positions="untaught"), "lane 'A' is 'taught'"),
        (lambda f: f.assign(seed="x"), "column 'seed' must be an integer"),
        (lambda f: f.assign(episode_time=""), "column 'episode_time'"),
        (lambda f: f.assign(failure="late"), "successful trial carries"),
        (lambda f: pd.concat([f, f]), "listed twice"),
        (lambda f: f.iloc[0:0], "no trials"),
    ],
)
def test_bad_trials_files(tmp_path, edit, message):
    frame = edit(pd.DataFrame(_rows(), columns=list(TRIAL_COLUMNS)))
    path = tmp_path / "trials.csv"
    path.write_text(frame.to_csv(index=False))
    with pytest.raises(DataFormatError) as err:
        read_trials(path)
    assert message in str(err.value) and str(path) in str(err.value)


def test_empty_and_missing_files(tmp_path):
    empty = tmp_path / "trials.csv"
    empty.write_text("")
    with pytest.raises(DataFormatError, match="empty"):
        read_trials(empty)
    with pytest.raises(UpstreamMissingError, match="evaluate"):
        read_trials(tmp_path / "nope" / "trials.csv")


def test_same_trial_in_two_files(tmp_path):
    a = write_trials(tmp_path / "a" / "trials.csv", _rows())
    b = write_trials(tmp_path / "b" / "trials.csv", _rows())
    with pytest.raises(DataFormatError, match="hold the same trial"):
        read_trials_files([a, b])
    assert len(read_trials_files([a, b], allow_duplicates=True)) == 2
