"""studies/seeds.py: a configuration's runs over seeds, with the training-condition successes and the worst cell."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("seeds_study", ROOT / "studies" / "seeds.py")
study = importlib.util.module_from_spec(spec)
spec.loader.exec_module(study)


def _run(folder: Path, run: str, seed: int, successes: dict[tuple[str, str], int], trials: int = 3) -> None:
    """A run as the pipeline lays it out: ``trials`` Table I trials per (condition, lane) with the given successes."""
    rows = []
    for (condition, lane), wins in successes.items():
        for t in range(trials):
            ok = t < wins
            rows.append({"task": "table1", "condition": condition, "lane": lane, "trial": t, "success": ok,
                         "positions": "taught" if lane in "ACE" else "untaught", "failure": "" if ok else "knocked"})
    rows.append({"task": "disturbance", "condition": "fixed-50", "lane": "C", "trial": 0, "success": True,
                 "positions": "taught", "failure": ""})  # another task: not counted
    results = folder / "results" / run
    results.mkdir(parents=True)
    pd.DataFrame(rows).to_csv(results / "trials.csv", index=False)
    (folder / "models" / run).mkdir(parents=True)
    (folder / "models" / run / "metrics.json").write_text(json.dumps({"seed": seed, "best_val_loss": 0.001}))
    (folder / "results" / "validation" / run).mkdir(parents=True)
    pd.DataFrame({"checkpoint": ["best", "last"], "epochs": [9, 10], "successes": [3, 5], "trials": [8, 8],
                  "chosen": [False, True]}).to_csv(folder / "results" / "validation" / run / "checkpoints.csv", index=False)


def test_runs_are_tabulated_per_configuration_over_seeds(tmp_path):
    a0, a1, b = tmp_path / "a0", tmp_path / "a1", tmp_path / "b"
    _run(a0, "proposed-lstm-s0", 0, {("fixed-50", "A"): 3, ("fixed-100", "C"): 1, ("fixed-68", "A"): 3, ("step-50-100", "B"): 0})
    _run(a1, "proposed-lstm-s1", 1, {("fixed-50", "A"): 2, ("fixed-100", "C"): 3, ("fixed-68", "A"): 0, ("step-50-100", "B"): 2})
    _run(b, "proposed-lstm-s0", 0, {("fixed-50", "A"): 3, ("fixed-100", "C"): 3, ("fixed-68", "A"): 3, ("random", "B"): 3})
    _run(b, "conventional-lstm-s0", 0, {("fixed-50", "A"): 0})
    out = tmp_path / "out"
    study.main(["--folder", f"a={a0}", "--folder", f"a={a1}", "--folder", f"b={b}", "--runs", "proposed-*",
                "--trials", "3", "--out", str(out)])
    rows = pd.read_csv(out / "seeds.csv")
    assert list(rows.label) == ["a", "a", "b"] and list(rows.successes) == [7, 7, 12] and set(rows.trials) == {12}
    # training conditions: taught lanes at fixed 50, 75, 100 rpm (fixed-68 and untaught lanes are not)
    assert list(rows.training_successes) == [4, 5, 6] and set(rows.training_trials) == {6}
    assert list(rows.worst_cell) == ["step-50-100, untaught", "fixed-68, taught", "fixed-100, taught"]
    assert list(rows.worst_successes) == [0, 0, 3]
    assert list(rows.knocked) == [5, 5, 0] and list(rows.validation_successes) == [5, 5, 5]
    # per belt condition, with the trials each: a run without a condition leaves it empty
    assert list(rows["fixed-100"]) == [1, 3, 3] and list(rows["step-50-100"].fillna(-1)) == [0, 2, -1]
    assert list(rows["random"]) == [0, 0, 3] and set(rows.condition_trials) == {3}  # `random` was a column before
    summ = study.summary(rows)
    assert summ.loc["a", "mean"] == 7 and summ.loc["a", "runs"] == 2 and summ.loc["a", "knocked"] == 10
    text = (out / "seeds.md").read_text()
    assert "| a | 2 | 7 ± 0 [7–7] of 12 | 4 of 6 |" in text
    assert "| b | proposed-lstm-s0 | 12/12 | 6/6 | 9 / 3 | 9 / 0 / 3 | 3/3 (fixed-100, taught) | 5/8 (last) |" in text
    assert (out / "seeds.png").stat().st_size > 10_000


def test_bad_folders_are_one_line_errors(tmp_path):
    with pytest.raises(SystemExit, match="expected LABEL=FOLDER"):
        study.main(["--folder", "nolabel", "--out", str(tmp_path / "out")])
    with pytest.raises(SystemExit, match="has no results/ folder"):
        study.main(["--folder", f"x={tmp_path}", "--out", str(tmp_path / "out")])
    (tmp_path / "results").mkdir()
    with pytest.raises(SystemExit, match="has Table I trials"):
        study.main(["--folder", f"x={tmp_path}", "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()


def test_recorded_rows_stand_beside_new_runs(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    _run(a, "proposed-lstm-s0", 0, {("fixed-50", "A"): 3, ("step-50-100", "B"): 1})
    _run(b, "proposed-lstm-s0", 0, {("fixed-50", "A"): 2, ("step-50-100", "B"): 2})
    study.main(["--folder", f"old={a}", "--trials", "3", "--out", str(tmp_path / "first")])
    archive = pd.read_csv(tmp_path / "first" / "seeds.csv")
    archive.insert(0, "study", "earlier")  # as reports/ablations_runs.csv gathers them
    archive.to_csv(tmp_path / "runs.csv", index=False)
    out = tmp_path / "out"
    study.main(["--recorded", f"old={tmp_path / 'runs.csv'}", "--folder", f"new={b}", "--trials", "3", "--out", str(out)])
    rows = pd.read_csv(out / "seeds.csv")
    assert list(rows.label) == ["old", "new"] and list(rows.successes) == [4, 4] and "study" not in rows
    assert list(rows.step) == [1, 2]
    assert "| old | 1 | 4 ± – [4–4] of 6 |" in (out / "seeds.md").read_text()
    with pytest.raises(SystemExit, match="no row labelled 'gone'"):
        study.main(["--recorded", f"gone={tmp_path / 'runs.csv'}", "--out", str(tmp_path / "x")])
    with pytest.raises(SystemExit, match="compare runs over the same trials"):
        study.main(["--recorded", f"old={tmp_path / 'runs.csv'}", "--folder", f"new={b}", "--trials", "2",
                    "--out", str(tmp_path / "y")])
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
