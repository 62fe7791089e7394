"""The design-study table: configurations grouped over seeds, from a sweep's job folders."""

import math

import pandas as pd

from movgrasp.analysis.ablations import ablations_markdown, build_ablations, configuration_of, job_overrides
from movgrasp.analysis.report_config import report_config_from_dict
from movgrasp.analysis.reporting import build_report

from .synthetic import trial_rows, write_trials


def test_configuration_drops_only_the_seed():
    assert configuration_of(["seed=2", "train.lr=0.01", "experiment=ablation"]) == "experiment=ablation train.lr=0.01"
    assert configuration_of(["seed=0"]) == "baseline"


def test_job_overrides_found_above_the_trials_file(tmp_path):
    job = tmp_path / "sweep" / "3"
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "overrides.yaml").write_text("- seed=1\n- train.lr=0.01\n")
    found, overrides = job_overrides(job / "results" / "proposed-lstm-s1" / "trials.csv", tmp_path / "sweep")
    assert found == job and overrides == ["seed=1", "train.lr=0.01"]
    (job / ".hydra" / "overrides.yaml").write_text("{not: [yaml")
    assert job_overrides(job / "results" / "r" / "trials.csv", tmp_path / "sweep")[1] == ["(unreadable overrides.yaml)"]


def test_groups_seeds_and_finds_each_seeds_worst_cell():
    rows = []
    # Configuration a: seed 0 perfect; seed 1 fails every step-50-100 trial at untaught lanes.
    rows += [dict(r, configuration="a") for r in trial_rows("proposed", "lstm", 0, lambda c, l: 1.0)]
    rows += [dict(r, configuration="a") for r in trial_rows(
        "proposed", "lstm", 1, lambda c, l: 0.0 if (c == "step-50-100" and l in "BD") else 1.0)]
    rows += [dict(r, configuration="b") for r in trial_rows("proposed", "lstm", 0, lambda c, l: 0.5)]
    table = build_ablations(pd.DataFrame(rows)).set_index("configuration")
    assert table.loc["a", "seeds"] == "0 1" and table.loc["b", "seeds"] == "0"
    assert table.loc["a", "trials_per_lane_condition"] == 4
    assert table.loc["a", "taught_fixed_mean"] == 1.0
    # untaught step: seed 0 all 8 trials of 2 conditions x 2 lanes... 16 of 16; seed 1: 8 of 16.
    assert table.loc["a", "untaught_step_mean"] == 0.75
    assert math.isclose(table.loc["a", "untaught_step_sd"], pd.Series([1.0, 0.5]).std())
    assert "s1: 0 % (step-50-100, untaught)" in table.loc["a", "worst_cell_per_seed"]
    assert "s0: 100 %" in table.loc["a", "worst_cell_per_seed"]
    assert math.isnan(table.loc["b", "total_sd"])  # one seed: no spread
    md = ablations_markdown(table.reset_index())
    assert md.count("\n| `") == 2 and "| `b` | 0 | 4 | 50 [" in md


def test_report_of_a_sweep_writes_the_ablation_table(tmp_path):
    sweep = tmp_path / "sweep"
    for job, (overrides, seed, rate) in enumerate(((["seed=0"], 0, 1.0), (["seed=1"], 1, 0.5),
                                                   (["seed=0", "train.lr=0.01"], 0, 0.25))):
        write_trials(sweep / str(job) / "results" / f"proposed-lstm-s{seed}" / "trials.csv",
                     trial_rows("proposed", "lstm", seed, lambda c, l: rate))
        (sweep / str(job) / ".hydra").mkdir(parents=True)
        (sweep / str(job) / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    build_report(report_config_from_dict({"sweep_dir": str(sweep), "pca": {"enabled": False}},
                                         {"models": str(tmp_path / "models"), "raw": str(tmp_path / "raw")}))
    table = pd.read_csv(sweep / "report" / "tables" / "ablations.csv").set_index("configuration")
    assert list(table.index) == ["baseline", "train.lr=0.01"]
    assert table.loc["baseline", "seeds"] == "0 1" and table.loc["baseline", "total_mean"] == 0.75
    assert table.loc["train.lr=0.01", "total_mean"] == 0.25
    assert "train.lr=0.01" in (sweep / "report" / "tables" / "ablations.md").read_text()


def test_perception_and_execution_rates_and_attention_columns():
    # Half the trials succeed; of the failures, those at lanes A and B never reached the object.
    rows = [dict(r, configuration="c") for r in trial_rows(
        "proposed", "lstm", 0, lambda c, l: 0.5, failure=lambda c, l, k: "no_reach" if l in "AB" else "dropped")]
    attention = {("c", 0): {"object_x_r2": 0.9812, "min_tracking_keypoints": 2, "mean_object_sensitivity_rad": 0.25}}
    row = build_ablations(pd.DataFrame(rows), attention=attention).iloc[0]
    # 160 trials: 80 successes, 32 never reached (lanes A, B: 2 of 4 trials x 8 conditions x 2 lanes).
    assert row["reached_mean"] == (160 - 32) / 160
    assert row["held_given_reached_mean"] == 80 / 128
    assert row["attention_per_seed"] == "s0: 0.98/2/0.25"
    md = ablations_markdown(build_ablations(pd.DataFrame(rows)))
    assert "| 80 | 62 | s0: 50 %" in md and md.rstrip().endswith("| s0: – |")
