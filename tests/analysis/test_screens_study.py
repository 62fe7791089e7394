"""studies/screens.py: which cheap screen ranks runs as their Table I successes do."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("screens_study", ROOT / "studies" / "screens.py")
study = importlib.util.module_from_spec(spec)
spec.loader.exec_module(study)


def _run(folder: Path, run: str, successes: list[int], metrics: dict, validation_rate: float | None) -> None:
    """A run as the pipeline lays it out: trials (2 cells x len/2 trials), training metrics, validation."""
    results = folder / "results" / run
    results.mkdir(parents=True)
    half = len(successes) // 2
    pd.DataFrame({
        "task": "table1", "condition": ["fixed-50"] * half + ["fixed-100"] * half, "lane": "C",
        "trial": list(range(half)) * 2, "success": successes,
        "failure": ["none" if s else "no_reach" for s in successes],
    }).to_csv(results / "trials.csv", index=False)
    (folder / "models" / run).mkdir(parents=True)
    (folder / "models" / run / "metrics.json").write_text(json.dumps(metrics))
    if validation_rate is not None:
        (folder / "results" / "validation" / run).mkdir(parents=True)
        (folder / "results" / "validation" / run / "metrics.json").write_text(
            json.dumps({"overall": {"rate": validation_rate, "successes": 0, "trials": 80}}))


def test_screens_rank_runs_against_their_table1_successes(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    # Table I successes over the first 2 trials per cell: 0, 1, 3, 4; the later trials all succeed.
    for folder, run, first, loss, rate in ((a, "proposed-lstm-s0", [0, 0, 0, 0], 0.001, 0.1),
                                           (a, "proposed-lstm-s1", [1, 0, 0, 0], 0.004, 0.3),
                                           (b, "proposed-lstm-s0", [1, 1, 1, 0], 0.003, 0.5),
                                           (b, "proposed-lstm-s1", [1, 1, 1, 1], 0.002, None)):
        successes = first[:2] + [1, 1] + first[2:] + [1, 1]
        attention = {"attention": {"mean_object_sensitivity_rad": 0.1 * sum(first)}} if folder == a else {}
        _run(folder, run, successes, {"best_val_loss": loss, "train_loss": loss, **attention}, rate)
    (a / "results" / "no-metrics").mkdir()
    (a / "results" / "no-metrics" / "trials.csv").write_text("task,trial,success,failure\n")
    out = tmp_path / "out"
    study.main(["--folder", f"a={a}", "--folder", f"b={b}", "--trials", "2", "--out", str(out)])
    rows = pd.read_csv(out / "screens.csv")
    assert list(rows.successes) == [0, 1, 3, 4] and set(rows.trials) == {4}
    corr = study.correlations(rows).set_index("screen")
    assert corr.loc["validation_rate", "runs"] == 3 and corr.loc["validation_rate", "spearman"] == pytest.approx(1.0)
    assert corr.loc["best_val_loss", "spearman"] == pytest.approx(0.2)  # ranks 1 4 3 2 against 1 2 3 4: 1 - 6 * 8 / 60
    assert corr.loc["object_sensitivity_rad", "runs"] == 2 and pd.isna(corr.loc["object_sensitivity_rad", "spearman"])
    table = (out / "screens.md").read_text()
    assert "| `validation_rate` |" in table and "| +1.00 |" in table and "| b | proposed-lstm-s1 | 4/4 | 0 | – |" in table
    assert (out / "screens.png").stat().st_size > 10_000
    every = tmp_path / "every"
    study.main(["--folder", f"a={a}", "--trials", "0", "--out", str(every)])
    assert list(pd.read_csv(every / "screens.csv").successes) == [4, 5]


def test_bad_folders_are_one_line_errors(tmp_path):
    with pytest.raises(SystemExit, match="expected LABEL=FOLDER"):
        study.main(["--folder", "nolabel", "--out", str(tmp_path / "out")])
    with pytest.raises(SystemExit, match="has no models/ and results/"):
        study.main(["--folder", f"x={tmp_path}", "--out", str(tmp_path / "out")])
    (tmp_path / "models").mkdir()
    (tmp_path / "results").mkdir()
    with pytest.raises(SystemExit, match="has both table1 trials and training metrics"):
        study.main(["--folder", f"x={tmp_path}", "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()
