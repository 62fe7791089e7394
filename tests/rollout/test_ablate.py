"""``movgrasp.ablate``: one design-study job trains a run, validates it and evaluates the chosen checkpoint.

A real Hydra multirun over ``eval.checkpoint=best,validated`` on the tiny twin demonstrations
(2 epochs, one Table I cell): the ``validated`` job runs the ``validate`` stage on the run it
trained and evaluates the checkpoint that stage chose, in its own job folder; the ``best`` job
skips validation.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

pytestmark = pytest.mark.slow  # trains twice for 2 epochs and runs 6 short episodes, in a subprocess

ROOT = Path(__file__).resolve().parents[2]


def _params(datasets: Path) -> dict:
    """The paper config with the tiny policy, 2 epochs and one Table I cell of 40-step episodes."""
    from movgrasp.models import EncoderConfig, ModelConfig

    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    tiny = ModelConfig(kind="lstm", encoder=EncoderConfig(kind="keypoint", channels=[4, 8], strides=[2, 2],
                                                           num_keypoints=4, feature_dim=6), hidden_dim=12)
    params["models"]["lstm"] = tiny.to_dict()
    params["train"].update(max_epochs=2, checkpoint_every_n_epochs=1, snapshot_every_n_epochs=1, resume=False)
    params["train"]["pretrain"]["steps"] = 0
    table1 = params["eval"]["tasks"]["table1"]
    table1.update(conditions=["fixed-100"], lanes=["C"], trials=2, episode_steps=40)
    params["eval"].update(run_tasks=["table1"], workers=0, record_images=False)
    params["validation"].update(trials=1, from_fraction=0.0)
    params["paths"].update(datasets=str(datasets), raw=str(datasets / "raw"), models="models", results="results")
    return params


def test_a_design_job_validates_the_run_it_trained_before_evaluating(tiny_checkpoint, tmp_path):
    datasets = tiny_checkpoint.parent.parent  # proposed.npz and test.npz of the tiny twin demonstrations
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(_params(datasets)))
    cmd = [sys.executable, "-m", "movgrasp.ablate", "-m", "--config-dir", str(tmp_path), "--config-name", "params",
           f"hydra.sweep.dir={tmp_path / 'sweep'}", "hydra/job_logging=disabled", "hydra/hydra_logging=disabled",
           "method=proposed", "model=lstm", "seed=0", "eval.checkpoint=best,validated"]
    done = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    run = "proposed-lstm-s0"
    best, validated = (tmp_path / "sweep" / str(job) for job in (0, 1))

    # checkpoint=best: no validation; the evaluated checkpoint is the job's own best.ckpt.
    assert not (best / "results" / "validation").exists()
    assert not (best / "models" / run / "validated.ckpt").exists()
    evaluated = json.loads((best / "results" / run / "metrics.json").read_text())
    assert evaluated["checkpoint_sha256"] == hashlib.sha256((best / "models" / run / "best.ckpt").read_bytes()).hexdigest()

    # checkpoint=validated: every candidate scored on the validation seeds, the chosen one evaluated.
    scores = pd.read_csv(validated / "results" / "validation" / run / "checkpoints.csv")
    assert len(scores) >= 2  # best, the saved epochs, last
    chosen = validated / "models" / run / "validated.ckpt"
    evaluated = json.loads((validated / "results" / run / "metrics.json").read_text())
    assert evaluated["checkpoint_sha256"] == hashlib.sha256(chosen.read_bytes()).hexdigest()
    trials = pd.read_csv(validated / "results" / run / "trials.csv")
    assert len(trials) == 2 and set(trials.condition) == {"fixed-100"}
    # Nothing was written outside the job folders.
    assert not (tmp_path / "models").exists() and not (tmp_path / "results").exists()

    # Each job records what it cost; only the validated job spent time validating.
    times = [json.loads((job / "results" / "ablate.json").read_text()) for job in (best, validated)]
    for t in times:
        assert t["train_s"] > 0 and t["evaluate_s"] > 0 and t["finished"] > t["started"]
        assert t["total_s"] >= t["train_s"] + t["validate_s"] + t["evaluate_s"] - 0.01
    assert times[1]["validate_s"] > times[0]["validate_s"]

    # benchmarks.study_wall reads those records: the sweep from its first start to its last end.
    from benchmarks.study_wall import main as study_wall

    out = tmp_path / "bench"
    assert study_wall(["--from-sweep", str(tmp_path / "sweep"), "--seeds", "0", "--jobs", "1", "--out", str(out)]) == 0
    bench = json.loads((out / "benchmarks_study.json").read_text())
    assert bench["jobs_run"] == 2 and set(bench["job_s"]) == {"0", "1"}
    assert bench["wall_s"] == pytest.approx(max(t["finished"] for t in times) - min(t["started"] for t in times), abs=0.1)
    assert bench["configuration_s"] == pytest.approx(bench["wall_s"] / 2, abs=0.1)  # one seed per configuration, two jobs
    assert "One configuration × 1 seeds" in (out / "benchmarks_study.md").read_text()
