"""The benchmark harness : ``python -m benchmarks --quick`` writes both reports.

No timing is asserted: speed targets are reported beside the measures, never tested.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

# benchmarks/ sits at the repository root beside src/; pytest's `pythonpath` finds it.
from benchmarks import summarize
from benchmarks.__main__ import main
from benchmarks.report import check_targets, render_markdown

KEYS = (
    "render_ms", "physics_episode_s", "episode_s", "augment_s", "train_epoch_s", "train_total_s", "eval_grid_s",
    "transformer_step_ms",
)
STAT_KEYS = {"median", "p10", "p90", "n"}


def _fake_results(quick: bool) -> dict:
    stat = summarize([1.0, 2.0, 3.0])
    return {
        "machine": {"cpu": "cpu", "cores": 2, "cores_usable": 2, "ram_gib": 1.0, "python": "3", "torch": "t",
                    "mujoco": "m", "pytorch_lightning": "l", "numpy": "n", "dvc": "d", "mujoco_gl": "egl",
                    "load_average_start": [0.0, 0.0, 0.0], "load_average_end": [0.0, 0.0, 0.0]},
        "settings": {"quick": quick, "episode_steps": 140, "lstm_weights": "trained"},
        "episode_s": dict(stat, median=0.6),
        "episode_over_floor": 1.2,
        "policy_step_ms": {"lstm": dict(stat, params=10, weights="trained", cpu_p50=0.5, cpu_p99=0.9)},
        "policy_step_ms_p50": {"lstm": 0.5},
        "policy_step_ms_p99": {"lstm": 4.0},
        "eval_grid_s": dict(stat, episodes=800, workers=2, batch_size=20),
        "train_total_s": dict(stat, epochs=8),
        "repro_noop_s": {"skipped": "no dvc.lock"},
        "bench_total_s": 500.0,
    }


def test_targets_and_markdown_from_results():
    results = _fake_results(quick=False)
    targets = check_targets(results)
    assert targets["episode_s"]["met"] is False
    assert targets["episode_over_floor"]["met"] is True
    assert targets["policy_step_ms_p50 (lstm)"]["met"] is True
    assert targets["policy_step_ms_p99 (lstm)"]["met"] is False
    assert targets["eval_grid_s"]["met"] is True
    assert targets["train_total_s"]["met"] is None  # 8 epochs: not the paper's 600
    assert targets["repro_noop_s"]["met"] is None
    assert targets["bench_total_s"]["met"] is True
    results["targets"] = targets
    text = render_markdown(results)
    assert "✓" in text and "✗" in text and "(n/a)" in text
    assert "skipped: no dvc.lock" in text


@pytest.mark.slow
def test_quick_run_writes_both_reports(tmp_path):
    code = main(["--quick", "--out", str(tmp_path), "--skip", "repro"])
    data = json.loads((tmp_path / "benchmarks.json").read_text())
    assert code == 0, data["errors"]
    for key in KEYS:
        assert STAT_KEYS <= set(data[key]), key
    for kind in ("lstm", "gru", "ffn", "tdnn"):
        assert STAT_KEYS <= set(data["policy_step_ms"][kind])
        assert data["policy_step_ms_p50"][kind] > 0 and data["policy_step_ms_p99"][kind] > 0
    assert data["transformer_step_ms_p50"] > 0 and data["transformer_step_ms_p99"] > 0
    assert data["transformer_params"] > 0 and data["lstm_params"] > 0
    assert data["episode_floor_s"] > 0 and data["episode_over_floor"] > 0
    assert data["lockstep"]["speedup"] > 0
    spec = yaml.safe_load((Path(__file__).parents[1] / "params.yaml").read_text())["augment"]["proposed"]
    per_delay = len(spec["speed_ratios"]) + len(spec.get("speed_changes") or []) * len(spec["change_leads_s"])
    assert data["augment_s"]["sequences"] == 3 * per_delay * len(spec["delay_steps"]) and data["augment_s"]["sources"] == 3
    for key in ("cpu", "cpu_capability", "cores", "ram_gib", "python", "torch", "mujoco", "load_average_start"):
        assert key in data["machine"]
    assert data["settings"]["quick"] is True
    assert set(data["targets"]) >= {"episode_s", "eval_grid_s", "train_total_s", "repro_noop_s"}
    text = (tmp_path / "benchmarks.md").read_text()
    for needle in ("# Benchmarks", "## Machine", "`episode_s`", "`transformer_step_ms`", "`eval_grid_s`",
                   "`repro_noop_s`", "(n/a)", data["machine"]["cpu"]):
        assert needle in text, needle


# --- the full repro's wall time (benchmarks.repro_wall), with real git and DVC on a tiny pipeline


def _tiny_dvc_repo(path: Path) -> Path:
    import subprocess
    import sys

    from movgrasp.parallel_repro import stage_env

    path.mkdir(parents=True)
    (path / "dvc.yaml").write_text(
        "stages:\n"
        "  a:\n    cmd: echo alpha > a.txt\n    outs: [a.txt]\n"
        "  b:\n    foreach: [x, y]\n    do:\n      cmd: cat a.txt > b-${item}.txt\n      deps: [a.txt]\n"
        "      outs:\n        - b-${item}.txt\n"
    )
    dvc = str(Path(sys.executable).parent / "dvc")
    for cmd in (["git", "init", "-q"], ["git", "config", "user.email", "t@localhost"], ["git", "config", "user.name", "t"],
                [dvc, "init", "-q"], ["git", "add", "-A"], ["git", "commit", "-qm", "tiny"]):
        subprocess.run(cmd, cwd=path, check=True, capture_output=True, env=stage_env())
    return path


def test_repro_wall_clones_runs_the_repro_and_reports_each_stage(tmp_path):
    from benchmarks.repro_wall import REPRO_GOAL_S, main as repro_wall

    repo = _tiny_dvc_repo(tmp_path / "repo")
    out = tmp_path / "out"
    assert repro_wall(["--repo", str(repo), "--clone", str(tmp_path / "clone"), "--jobs", "2", "--out", str(out)]) == 0
    result = json.loads((out / "benchmarks_repro.json").read_text())
    assert set(result["stage_s"]) == {"a", "b@x", "b@y"} and result["stages_run"] == 3
    assert result["stage_kind_s"].keys() == {"a", "b"}
    assert 0 < result["stage_sum_s"] and 0 < result["wall_s"] and result["goal_s"] == REPRO_GOAL_S
    assert (tmp_path / "clone" / "b-y.txt").read_text() == "alpha\n"  # the repro ran in the clone, not in repo
    assert not (repo / "b-y.txt").exists()
    assert "| b | 2 |" in (out / "benchmarks_repro.md").read_text()
    # The same figures from the clone's log, without a new run.
    again = tmp_path / "again"
    repro_wall(["--from-log", str(tmp_path / "clone" / "repro.log"), "--jobs", "2", "--out", str(again)])
    assert json.loads((again / "benchmarks_repro.json").read_text())["stage_s"] == result["stage_s"]
    # A fresh clone is the point: an existing folder, or a log of a repro that did not finish, is refused.
    with pytest.raises(SystemExit, match="already exists"):
        repro_wall(["--repo", str(repo), "--clone", str(tmp_path / "clone"), "--out", str(out)])
    unfinished = tmp_path / "unfinished.log"
    unfinished.write_text("[    1.0 s] done   a  (1.0 s)\n")
    with pytest.raises(SystemExit, match="did not finish"):
        repro_wall(["--from-log", str(unfinished), "--out", str(out)])


# --- one design-study configuration's wall time (benchmarks.study_wall); the real sweep is tests/rollout/test_ablate.py


def test_study_wall_names_the_record_that_is_wrong(tmp_path):
    from benchmarks.study_wall import main as study_wall

    with pytest.raises(SystemExit, match="no \\*/results/ablate.json"):
        study_wall(["--from-sweep", str(tmp_path), "--out", str(tmp_path / "out")])
    record = tmp_path / "0" / "results" / "ablate.json"
    record.parent.mkdir(parents=True)
    record.write_text('{"started": 1.0, "finished": 5.0, "train_s": 2.0, "validate_s": 1.0, "evaluate_s": 1.0}')
    with pytest.raises(SystemExit, match="0/results/ablate.json: missing or non-numeric total_s"):
        study_wall(["--from-sweep", str(tmp_path), "--out", str(tmp_path / "out")])
    with pytest.raises(SystemExit, match="--seeds 'a,b'"):
        study_wall(["--from-sweep", str(tmp_path), "--seeds", "a,b"])
    with pytest.raises(SystemExit, match="--datasets and --raw go together"):
        study_wall(["--datasets", str(tmp_path)])
    assert not (tmp_path / "out").exists()  # nothing half-written
