"""studies/step_timing.py: step-condition trials split by when the belt step falls before the object's arrival."""

from __future__ import annotations

import importlib.util
from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest
import yaml

from movgrasp.rollout.backends import sim_reset_options
from movgrasp.rollout.eval_config import EventConfig
from movgrasp.rollout.grid import TrialSpec
from movgrasp.world import WorldConfig

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("step_timing_study", ROOT / "studies" / "step_timing.py")
study = importlib.util.module_from_spec(spec)
spec.loader.exec_module(study)

SEEDS = list(range(100000, 100040))


def _params(path: Path, lead) -> Path:
    path.write_text(yaml.safe_dump({"world": {"step_before_arrival_s": list(lead)}}))
    return path


def _run(folder: Path, run: str, outcome) -> None:
    """Step and fixed trials, each's success and failure given by ``outcome(condition, trial_seed)``."""
    rows = []
    for condition in ("step-50-100", "step-100-50", "fixed-50"):
        for i, seed in enumerate(SEEDS):
            ok, failure = outcome(condition, seed)
            rows.append({"task": "table1", "condition": condition, "lane": "C", "positions": "taught", "trial": i,
                         "trial_seed": seed, "success": int(ok), "failure": failure})
    rows.append({"task": "disturbance", "condition": "step-50-100", "lane": "C", "positions": "taught", "trial": 0,
                 "trial_seed": 1, "success": 0, "failure": "knocked"})  # another task: left out
    (folder / "results" / run).mkdir(parents=True)
    pd.DataFrame(rows).to_csv(folder / "results" / run / "trials.csv", index=False)


def _twin_lead(condition: str, seed: int, world: WorldConfig) -> float:
    trial = TrialSpec("table1", condition, "C", "red_cylinder", 0, seed, "none", 140, "taught")
    return sim_reset_options(trial, world, EventConfig())["profile"].step_before_arrival_s


@pytest.mark.parametrize("lead", [(0.5, 1.5), (0.2, 2.0)])
def test_the_lead_is_the_one_the_evaluation_gives_the_twin(tmp_path, lead):
    _run(tmp_path / "a", "proposed-tdnn-s0", lambda c, s: (True, ""))
    world = replace(WorldConfig(), step_before_arrival_s=lead)
    d = study.step_trials([("a", tmp_path / "a")], "*", study.step_lead_range(_params(tmp_path / "p.yaml", lead)))
    assert set(d.condition) == {"step-50-100", "step-100-50"} and len(d) == 2 * len(SEEDS)
    for row in d.itertuples():
        assert row.lead_s == _twin_lead(row.condition, row.trial_seed, world)
    # one draw per trial seed, the same for both step conditions
    assert lead[0] <= d.lead_s.min() and d.lead_s.max() <= lead[1] and d.lead_s.nunique() == len(SEEDS)


def test_trials_are_counted_per_label_condition_and_lead_bin(tmp_path):
    world = WorldConfig()
    late = {(c, s) for c in ("step-50-100", "step-100-50") for s in SEEDS if _twin_lead(c, s, world) < 1.0}
    # succeed when the step comes early (>= 1 s before arrival), knocked when late; the second folder never succeeds
    _run(tmp_path / "a", "proposed-tdnn-s0", lambda c, s: (False, "knocked") if (c, s) in late else (True, ""))
    _run(tmp_path / "b", "proposed-tdnn-s1", lambda c, s: (False, "dropped"))
    _run(tmp_path / "b", "proposed-lstm-s0", lambda c, s: (True, ""))  # filtered out by --runs
    out = tmp_path / "out"
    study.main(["--folder", f"a={tmp_path / 'a'}", "--folder", f"b={tmp_path / 'b'}", "--runs", "proposed-tdnn-*",
                "--params", str(_params(tmp_path / "p.yaml", world.step_before_arrival_s)), "--bins", "2",
                "--out", str(out)])
    table = pd.read_csv(out / "step_timing.csv")
    assert list(dict.fromkeys(table.label)) == ["a", "b"]
    assert set(zip(table.lead_from_s, table.lead_to_s)) == {(0.5, 1.0), (1.0, 1.5)}
    a = table[table.label == "a"].set_index(["condition", "lead_from_s"])
    for condition in ("step-50-100", "step-100-50"):
        n_late = sum(1 for c, _ in late if c == condition)
        assert a.loc[(condition, 0.5), "trials"] == n_late and a.loc[(condition, 0.5), "successes"] == 0
        assert a.loc[(condition, 0.5), "knocked"] == n_late
        assert a.loc[(condition, 1.0), "trials"] == len(SEEDS) - n_late
        assert a.loc[(condition, 1.0), "rate"] == 1.0 and a.loc[(condition, 1.0), "rate_low"] < 1.0
    b = table[table.label == "b"]
    assert b.successes.sum() == 0 and b.dropped.sum() == b.trials.sum() == 2 * len(SEEDS)
    assert "| a | step-50-100 | 0.5–1 | 0/" in (out / "step_timing.md").read_text()
    assert (out / "step_timing.png").stat().st_size > 10_000


def test_bad_input_is_refused_with_one_line(tmp_path):
    _run(tmp_path / "a", "proposed-tdnn-s0", lambda c, s: (True, ""))
    good = _params(tmp_path / "p.yaml", (0.5, 1.5))
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump({"world": {}}))
    cases = [
        (["--folder", f"a={tmp_path / 'a'}", "--params", str(tmp_path / "bad.yaml")], "world.step_before_arrival_s"),
        (["--folder", f"a={tmp_path / 'a'}", "--params", str(good), "--runs", "none-*"], "no step-condition"),
        (["--folder", f"a={tmp_path / 'missing'}", "--params", str(good)], "has no results/"),
        (["--folder", f"a={tmp_path / 'a'}", "--params", str(good), "--bins", "0"], "--bins 0"),
        (["--params", str(good)], "--folder"),
    ]
    for args, message in cases:
        with pytest.raises(SystemExit) as err:
            study.main([*args, "--out", str(tmp_path / "out")])
        assert message in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "out").exists()
