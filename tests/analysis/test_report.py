import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from movgrasp.analysis.report_config import report_config_from_dict
from movgrasp.analysis.reporting import OUTPUTS, SWEEP_OUTPUTS, build_report
from movgrasp.errors import ConfigError, DataFormatError, UpstreamMissingError

from .synthetic import (
    camera_frames,
    trial_rows,
    write_metrics,
    write_rollout,
    write_slow_demos,
    write_tiny_checkpoint,
    write_trials,
)

ROOT = Path(__file__).resolve().parents[2]


def _robust_rows(method, model, seed, success):
    rows = []
    for task, obj, cond in (("disturbance", "red_cylinder", "fixed-50"), ("rolling-ball", "red_ball", "fixed-50"),
                            ("irregular", "apple", "fixed-50"), ("untaught-objects", "blue_container", "fixed-88"),
                            ("untaught-objects", "red_box", "fixed-88")):
        rate = 0.0 if "blue" in obj else success
        rows += trial_rows(method, model, seed, lambda c, l: rate, trials_per_cell=3, task=task, conditions=(cond,),
                           lanes=("C",), obj=obj, failure="no_reach" if "blue" in obj else "late")
    return rows


RUNS = {
    "proposed-lstm-s0": ("proposed", "lstm", 0, lambda c, l: 0.75 if c == "fixed-100" else 1.0, 0.67),
    "proposed-lstm-s1": ("proposed", "lstm", 1, lambda c, l: 1.0, 1.0),
    "conventional-lstm-s0": ("conventional", "lstm", 0, lambda c, l: 1.0 if l in "ACE" else 0.25, 0.0),
    "proposed-ffn-s0": ("proposed", "ffn", 0, lambda c, l: 0.0, 0.0),
}


@pytest.fixture
def tree(tmp_path):
    for run, (method, model, seed, rate, robust) in RUNS.items():
        rows = trial_rows(method, model, seed, rate) + _robust_rows(method, model, seed, robust)
        write_trials(tmp_path / "results" / run / "trials.csv", rows)
        write_metrics(tmp_path / "models" / run / "metrics.csv", seed=seed, decay=0.08 + 0.02 * seed)
    write_rollout(tmp_path / "results" / "proposed-lstm-s0" / "rollouts" / "fixed-100_C_0.npz", camera_frames(),
                  {"condition": "fixed-100", "lane": "C", "success": True, "grasp_time": 6.0})
    return tmp_path


def _cfg(tree, **extra):
    values = {"pca": {"enabled": False}}
    values.update(extra)
    paths = {"results": str(tree / "results"), "models": str(tree / "models"), "raw": str(tree / "raw"),
             "reports": str(tree / "reports")}
    return report_config_from_dict(values, paths, runs={name: {} for name in RUNS})


def test_report_without_pca(tree):
    summary = build_report(_cfg(tree))
    reports = tree / "reports"
    for rel in OUTPUTS:
        assert (reports / rel).is_file(), rel
    table = pd.read_csv(reports / "tables" / "table1.csv")
    assert list(dict.fromkeys(table["row"])) == ["a", "b", "c", "d", "e", "f"]
    cell = table[(table["row"] == "c") & (table["condition"] == "fixed-100")].iloc[0]
    assert (cell["successes"], cell["trials"]) == (3 * 3 + 3 * 4, 24)  # s0 3/4 per taught lane, s1 4/4
    assert table.loc[table["row"] == "e", "paper_success_rate"].isna().all()
    text = (reports / "report.md").read_text()
    assert "Untaught positions, lstm" in text and "figures/pca_lstm.png" in text
    assert "PCA is switched off" in text
    rob = pd.read_csv(reports / "tables" / "robustness.csv")
    blue = rob[(rob["object"] == "blue_container") & (rob["model"] == "lstm") & (rob["method"] == "proposed")].iloc[0]
    assert blue["share_no_reach"] == 1.0
    metrics = json.loads((reports / "metrics.json").read_text())
    assert metrics["proposed-lstm"]["taught"]["trials"] == 8 * 3 * 4 * 2
    assert not [p for p in tree.iterdir() if p.name.startswith(".reports")]
    assert summary["files"]


@pytest.mark.slow
def test_report_with_pca(tree):
    write_slow_demos(tree / "raw" / "slow")
    for run, (method, model, seed, *_rest) in RUNS.items():
        write_tiny_checkpoint(tree / "models" / run / "best.ckpt", model, method, seed)
    build_report(_cfg(tree, pca={"enabled": True}))
    states = pd.read_csv(tree / "reports" / "tables" / "internal_states.csv")
    assert set(states["kind"]) == {"lstm", "ffn"} and len(states) == 4
    assert states["probe_speed_mean"].between(0, 1).all()
    probe = pd.read_csv(tree / "reports" / "tables" / "probe_accuracy.csv")
    assert len(probe) == 4 * 140
    assert "Internal states (lstm" in (tree / "reports" / "report.md").read_text()


def test_no_recurrent_policy(tree):
    write_slow_demos(tree / "raw" / "slow", steps=20)
    write_tiny_checkpoint(tree / "models" / "proposed-ffn-s0" / "last.ckpt", "ffn", "proposed", 0)
    (tree / "reports").mkdir()
    (tree / "reports" / "report.md").write_text("earlier report\n")
    with pytest.raises(DataFormatError, match="no recurrent policy"):
        build_report(_cfg(tree, pca={"enabled": True, "length": 20}))
    assert (tree / "reports" / "report.md").read_text() == "earlier report\n"
    assert not (tree / "reports" / "tables").exists()
    no_models = report_config_from_dict({}, {"results": str(tree / "results"), "models": str(tree / "none"),
                                             "raw": str(tree / "raw"), "reports": str(tree / "reports")})
    with pytest.raises(UpstreamMissingError, match="run the 'train' stage"):
        build_report(no_models)


def test_bad_input_leaves_reports_untouched(tree):
    build_report(_cfg(tree))
    before = {p: p.read_bytes() for p in (tree / "reports").rglob("*") if p.is_file()}
    bad = tree / "results" / "proposed-ffn-s0" / "trials.csv"
    frame = pd.read_csv(bad, dtype=str, keep_default_na=False)
    frame.loc[3, "lane"] = "Z"
    bad.write_text(frame.to_csv(index=False))
    with pytest.raises(DataFormatError, match=f"{bad}: line 5: column 'lane' has unknown value 'Z'"):
        build_report(_cfg(tree))
    after = {p: p.read_bytes() for p in (tree / "reports").rglob("*") if p.is_file()}
    assert after == before
    assert not [p for p in tree.iterdir() if p.name.startswith(".reports")]
    (tree / "results" / "conventional-lstm-s0" / "trials.csv").unlink()
    with pytest.raises(UpstreamMissingError, match="conventional-lstm-s0/trials.csv"):
        build_report(_cfg(tree))


def test_sweep_summary(tree):
    sweep = tree / "sweep"
    for job, n in (("0", 2), ("1", 3)):
        write_trials(sweep / job / "results" / "proposed-lstm-s0" / "trials.csv",
                     trial_rows("proposed", "lstm", 0, lambda c, l: 1.0, trials_per_cell=n))
        (sweep / job / ".hydra").mkdir(parents=True)
        (sweep / job / ".hydra" / "overrides.yaml").write_text(f"- eval.trials={n}\n")
    cfg = report_config_from_dict({"sweep_dir": str(sweep), "pca": {"enabled": False}},
                                  {"models": str(tree / "models"), "raw": str(tree / "raw")})
    assert cfg.out_dir == str(sweep / "report")
    summary = build_report(cfg)
    summary_table = pd.read_csv(sweep / "report" / "tables" / "sweep_summary.csv")
    assert list(summary_table["overrides"]) == ["eval.trials=2", "eval.trials=3"]
    assert list(summary_table["trials"]) == [8 * 5 * 2, 8 * 5 * 3]
    assert any("not pooled" in n for n in summary["notes"])
    for rel in SWEEP_OUTPUTS:
        assert (sweep / "report" / rel).is_file()


def test_config_errors():
    with pytest.raises(ConfigError, match=r"report\.pca: unknown keys \['colour'\]"):
        report_config_from_dict({"pca": {"colour": 1}})
    with pytest.raises(ConfigError, match="report.tables.conditions"):
        build_report(report_config_from_dict({"tables": {"conditions": ["fixed-51"]}}))


def _params(tree, tmp_path, **report):
    base = yaml.safe_load((ROOT / "conf" / "report" / "default.yaml").read_text())
    base["design_file"] = str(ROOT / base["design_file"])  # the stage runs in tmp_path
    base.update(report)
    params = {"seed": 0, "runs": {name: {"method": m, "model": mo, "seed": s} for name, (m, mo, s, *_r) in RUNS.items()},
              "paths": {"raw": str(tree / "raw"), "datasets": "x", "models": str(tree / "models"),
                        "results": str(tree / "results"), "reports": str(tree / "reports")},
              "report": base}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))


def _stage(tmp_path, *overrides):
    cmd = [sys.executable, "-m", "movgrasp.report", "--config-dir", str(tmp_path), "--config-name", "params",
           "hydra.run.dir=.", "hydra.output_subdir=null", "hydra/job_logging=disabled",
           "hydra/hydra_logging=disabled", *overrides]
    return subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)


@pytest.mark.slow
def test_stage_command_line(tree, tmp_path):
    _params(tree, tmp_path)
    done = _stage(tmp_path, "report.pca.enabled=false")
    assert done.returncode == 0, done.stderr
    assert (tree / "reports" / "report.md").is_file()
    (tree / "results" / "proposed-lstm-s1" / "trials.csv").write_text("")
    failed = _stage(tmp_path, "report.pca.enabled=false")
    assert failed.returncode == 2
    lines = failed.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("movgrasp report: error: ")
    assert "proposed-lstm-s1/trials.csv" in lines[0] and "empty" in lines[0]


@pytest.mark.parametrize("primary, expected", [("tdnn", "lstm"), ("lstm", "lstm"), ("gru", "gru")])
def test_the_fig5_reading_compares_the_methods_recurrent_states(primary, expected):
    """Table I's model when it is recurrent and has both methods, else the first recurrent model that has."""
    from movgrasp.analysis.reading import _reading_states

    policies = [("proposed", "tdnn", "tdnn", 0.9), ("conventional", "tdnn", "tdnn", 0.5), ("proposed", "lstm", "lstm", 0.8),
                ("conventional", "lstm", "lstm", 0.4), ("proposed", "gru", "gru", 0.7), ("conventional", "gru", "gru", 0.3),
                ("proposed", "ffn", "ffn", 0.6)]
    states = pd.DataFrame([{"method": m, "model": mo, "kind": k, "seed": 0, "silhouette_speed": 0.1, "silhouette_lane": 0.2,
                            "probe_speed_mean": acc, "probe_lane_mean": 0.5, "chance_speed": 1 / 3, "chance_lane": 1 / 3}
                           for m, mo, k, acc in policies])
    cfg = report_config_from_dict({"tables": {"primary_model": primary}}, {"results": "r", "models": "m", "raw": "w",
                                                                          "reports": "o"})
    lines = _reading_states(states, cfg)
    fig5 = [line for line in lines if line.startswith("Internal states")]
    assert len(fig5) == 1 and fig5[0].startswith(f"Internal states ({expected}, mean over seeds)")
    accuracy = {mo: acc for m, mo, _, acc in policies if m == "proposed"}
    assert f"accuracy {accuracy[expected]:.2f} (proposed)" in fig5[0]
    # every feed-forward policy gets its own line, Table I's tdnn rows among them
    assert [line.split(" (")[0] for line in lines if "named layer" in line] == ["conventional-tdnn", "proposed-ffn", "proposed-tdnn"]


def test_a_seed_ensemble_is_chosen_by_validation_and_tabled_but_not_pooled(tree):
    from movgrasp.seed_ensemble import ENSEMBLE_SEED

    results = tree / "results"
    validation = {"proposed-lstm-s0": (0, 0.5), "proposed-lstm-s1": (1, 0.75)}
    for run, (seed, rate) in validation.items():
        rows = [dict(r, trial_seed=r["trial_seed"] + 100000) for r in trial_rows("proposed", "lstm", seed, lambda c, l, r=rate: r)]
        write_trials(results / "validation" / run / "trials.csv", rows)
    folder = results / "ensembles" / "proposed-lstm"  # paths.ensembles
    write_trials(folder / "validation" / "trials.csv",
                 [dict(r, trial_seed=r["trial_seed"] + 100000) for r in trial_rows("proposed", "lstm", ENSEMBLE_SEED, lambda c, l: 1.0)])
    write_trials(folder / "table1" / "trials.csv",
                 trial_rows("proposed", "lstm", ENSEMBLE_SEED, lambda c, l: 0.5 if c == "step-50-100" else 1.0))
    build_report(_cfg(tree, ensembles_dir=str(results / "ensembles")))
    tables = tree / "reports" / "tables"
    pooled = pd.read_csv(tables / "table1.csv")
    cell = pooled[(pooled["row"] == "c") & (pooled["condition"] == "fixed-100")].iloc[0]
    assert (cell["successes"], cell["trials"]) == (3 * 3 + 3 * 4, 24)  # the seeds' trials only
    selection = pd.read_csv(tables / "selection.csv").set_index("seed")
    assert selection.loc[ENSEMBLE_SEED, "selected"] and not selection.loc[1, "selected"]
    selected = pd.read_csv(tables / "table1_selected.csv")
    step = selected[(selected["row"] == "c") & (selected["condition"] == "step-50-100")].iloc[0]
    assert (step["successes"], step["trials"]) == (6, 12)  # the ensemble's own Table I trials
    ensembles = pd.read_csv(tables / "table1_ensembles.csv")
    assert set(ensembles["model"]) == {"lstm"} and ensembles["trials"].sum() == 8 * 5 * 4
    md = (tables / "table1_selected.md").read_text()
    assert "| proposed | lstm | ensemble |" in md and "seeds stepped together as one policy" in md


def test_validation_folders_of_runs_no_longer_configured_are_not_read(tree):
    """Removing a run from `runs` leaves its stage outputs behind (DVC keeps them); the selection must not see them."""
    from movgrasp.rollout.checkpoint_choice import choose

    results = tree / "results"
    for run, seed, rate in (("proposed-lstm-s0", 0, 0.5), ("proposed-lstm-s1", 1, 0.25), ("proposed-lstm-s7", 7, 1.0)):
        rows = [dict(r, trial_seed=r["trial_seed"] + 100000) for r in trial_rows("proposed", "lstm", seed, lambda c, l, r=rate: r)]
        write_trials(results / "validation" / run / "trials.csv", rows)
        choose(pd.DataFrame({"checkpoint": ["best"], "chunk_decay": [0.0], "epochs": [10], "successes": [int(rate * 80)],
                             "trials": [80]})).to_csv(results / "validation" / run / "checkpoints.csv", index=False)
    build_report(_cfg(tree))  # runs: RUNS, without proposed-lstm-s7
    tables = tree / "reports" / "tables"
    selection = pd.read_csv(tables / "selection.csv")
    lstm = selection[(selection["method"] == "proposed") & (selection["model"] == "lstm")].set_index("seed")
    assert list(lstm.index) == [0, 1] and lstm.loc[0, "selected"]  # s7 grasps every validation trial, but is no run
    assert set(pd.read_csv(tables / "checkpoints.csv")["run"]) == {"proposed-lstm-s0", "proposed-lstm-s1"}
    every = _cfg(tree)
    every.runs = []  # no run catalogue: every run folder is read
    build_report(every)
    assert 7 in set(pd.read_csv(tables / "selection.csv")["seed"])


def test_the_filmstrip_prefers_its_condition_and_else_shows_another_recorded_success(tree):
    from movgrasp.analysis.reporting import find_filmstrip

    cfg = _cfg(tree)
    files = [tree / "results" / run / "trials.csv" for run in RUNS]
    rollouts = tree / "results" / "proposed-lstm-s1" / "rollouts"
    write_rollout(rollouts / "table1-success.npz", camera_frames(steps=20), {"condition": "fixed-50", "lane": "A", "success": True})
    write_rollout(rollouts / "table1-failure.npz", camera_frames(steps=20), {"condition": "fixed-100", "lane": "A", "success": False})
    _, caption, path = find_filmstrip(files, cfg, "lstm")
    assert path.name == "fixed-100_C_0.npz" and "fixed-100, lane C" in caption  # the configured condition first
    (tree / "results" / "proposed-lstm-s0" / "rollouts" / "fixed-100_C_0.npz").unlink()
    images, caption, path = find_filmstrip(files, cfg, "lstm")
    assert path == rollouts / "table1-success.npz" and caption == "proposed-lstm-s1: successful grasp, fixed-50, lane A"
    assert images.shape == (20, 64, 128, 3)  # never the failed fixed-100 trial
    (rollouts / "table1-success.npz").unlink()
    assert find_filmstrip(files, cfg, "lstm") is None
