"""The whole DVC pipeline on the small config, for real, in a scratch copy of the repository.

One `dvc repro` of experiment=ci builds every stage; the tests then check the outputs,
that `python -m movgrasp.parallel_repro` (2 stages at once) on a copy of the same scratch
repository, in another folder, leaves the same dvc.lock and the same bytes (raw logs,
datasets, checkpoint files, trials, reports: the same config gives the same bytes in two
clean runs, wherever the repository lies), that a second `dvc repro` does
nothing, that changing one evaluation parameter re-runs only the stages that depend on it,
a queued two-experiment `dvc exp` sweep, and a Hydra multirun of two training jobs.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pytest
import yaml

from movgrasp.data.dataset import load_dataset
from movgrasp.data.episode import list_episodes, read_episode
from movgrasp.smoke import make_scratch_repo, repro

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


def _run(cmd, cwd, check=True):
    # DVC's queue worker and the stages it runs find `dvc` and `python` on PATH.
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(map(str, cmd))} failed:\n{proc.stdout}\n{proc.stderr}")
    return proc


def _ran_stages(output: str) -> set[str]:
    return {line.split("'")[1] for line in output.splitlines() if line.startswith("Running stage '")}


#: What a repro writes: every file here is compared between the serial and parallel runs.
OUTPUT_ROOTS = ("data", "models", "results", "reports")


def _written(repo: Path) -> dict[str, str]:
    """sha256 of every file the pipeline wrote, and of dvc.lock, by path."""
    files = [repo / "dvc.lock", *(f for top in OUTPUT_ROOTS for f in (repo / top).rglob("*") if f.is_file())]
    return {str(f.relative_to(repo)): hashlib.sha256(f.read_bytes()).hexdigest() for f in files}


@dataclass(frozen=True)
class SerialRun:
    repo: Path
    output: str
    seconds: float
    lock: str  # dvc.lock right after the repro
    written: dict[str, str]  # _written() right after the repro, before other tests change things
    git_status: str
    untouched_copy: Path  # the scratch repository as it was before the repro, elsewhere


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory) -> SerialRun:
    repo = make_scratch_repo(ROOT, tmp_path_factory.mktemp("smoke") / "repo", ["experiment=ci"])
    # the parallel run gets a copy of this very repository (not a second copy of the working
    # tree, which others may edit meanwhile)
    copy = tmp_path_factory.mktemp("smoke_parallel") / "repo"
    shutil.copytree(repo, copy, symlinks=True)
    seconds, output = repro(repo)
    print(f"small-config dvc repro: {seconds:.1f} s")
    return SerialRun(repo, output, seconds, (repo / "dvc.lock").read_text(), _written(repo),
                     _run(["git", "status", "--porcelain"], repo).stdout, copy)


@pytest.fixture(scope="module")
def pipeline(serial_run):
    return serial_run.repo, serial_run.output


def test_every_declared_output_exists_and_is_well_formed(pipeline):
    repo, output = pipeline
    params = yaml.safe_load((repo / "params.yaml").read_text())
    lock = yaml.safe_load((repo / "dvc.lock").read_text())
    runs = params["runs"]
    assert set(lock["stages"]) == {"teach", "augment", "replay", "ceiling", "report"} | {
        f"{s}@{r}" for s in ("train", "evaluate", "validate") for r in runs}
    for name, stage in lock["stages"].items():
        for out in stage.get("outs", []):
            assert (repo / out["path"]).exists(), f"{name}: declared output {out['path']} missing"
    # raw logs and datasets read back through their validating readers
    assert len(list_episodes(repo / "data/raw/slow")) == 3
    assert len(list_episodes(repo / "data/raw/manual")) == params["teach"]["manual_limit"]
    for path in list_episodes(repo / "data/raw/slow"):
        assert read_episode(path).meta["source"] == "sim"
    spec = params["augment"]["proposed"]  # 3 sources x (ratios + speed changes x leads) x delays
    per_delay = len(spec["speed_ratios"]) + len(spec.get("speed_changes") or []) * len(spec["change_leads_s"])
    assert len(load_dataset(repo / "data/datasets/proposed.npz")) == 3 * per_delay * len(spec["delay_steps"])
    for run in runs:
        metrics = json.loads((repo / "models" / run / "metrics.json").read_text())
        assert metrics["epochs"] == params["train"]["max_epochs"]
        trials = pd.read_csv(repo / "results" / run / "trials.csv")
        assert len(trials) > 0 and set(trials["success"]) <= {0, 1}
        # the generalisation task (models: [lstm]) runs for the lstm runs only
        assert ("generalisation" in set(trials["task"])) == (runs[run]["model"] == "lstm"), run
    # the ceiling: the ideal controller on the same generalisation grid, in the report beside the policies
    ceiling = pd.read_csv(repo / "results/ceiling/trials.csv")
    assert set(ceiling["task"]) == {"generalisation"} and set(ceiling["method"]) == {"ideal"}
    assert "## Beyond Table I" in (repo / "reports/report.md").read_text()
    # the replay ceiling: the first sequences of each dataset, teaching and fresh seeds, in the report
    replay = pd.read_csv(repo / "results/replay/replay.csv")
    assert len(replay) == 2 * 2 * len(params["replay"]["datasets"]) and set(replay["seed_kind"]) == {"teaching", "fresh"}
    assert replay[replay["dataset"] == "proposed"]["success"].sum() >= 3  # the demonstrations' own commands grasp
    assert "Replay ceiling" in (repo / "reports/report.md").read_text()
    # the attention screen in every run's training metrics
    assert all("attention" in json.loads((repo / "models" / r / "metrics.json").read_text()) for r in runs)
    # no stray Hydra folders
    assert not (repo / "outputs").exists() and not (repo / "multirun").exists()


def test_parallel_repro_leaves_the_serial_lock_file_and_bytes(serial_run):
    repo = serial_run.untouched_copy
    seconds, output = repro(repo, jobs=2)
    print(f"small-config repro: serial {serial_run.seconds:.1f} s, parallel (2 jobs) {seconds:.1f} s, "
          f"ratio {serial_run.seconds / seconds:.2f}")
    assert "(2 running)" in output, output  # two stages did run at once
    assert (repo / "dvc.lock").read_text() == serial_run.lock
    written = _written(repo)
    assert written.keys() == serial_run.written.keys()
    differ = sorted(path for path in written if written[path] != serial_run.written[path])
    assert not differ, f"parallel and serial repro wrote different bytes: {differ}"
    assert _run(["git", "status", "--porcelain"], repo).stdout == serial_run.git_status  # autostaged alike
    # and, like `dvc repro`, a second run finds everything up to date without starting a stage
    _, again = repro(repo, jobs=2)
    assert "start" not in again and "0 stages run" in again, again


def test_table1_has_its_cells(pipeline):
    repo, _ = pipeline
    params = yaml.safe_load((repo / "params.yaml").read_text())
    table = pd.read_csv(repo / "reports/tables/table1.csv")
    assert list(table.columns) == [
        "row", "method", "model", "positions", "condition", "successes", "trials",
        "success_rate", "ci_low", "ci_high", "paper_success_rate",
    ]
    table1 = params["eval"]["tasks"]["table1"]
    lanes = set(table1["lanes"])
    positions = {"taught" if lane in params["eval"]["taught_lanes"] else "untaught" for lane in lanes}
    for method in ("proposed", "conventional"):
        cells = table[(table.method == method) & (table.model == "lstm")]
        for condition in table1["conditions"]:
            for pos in positions:
                cell = cells[(cells.condition == condition) & (cells.positions == pos)]
                assert len(cell) == 1, (method, condition, pos)
                n_lanes = sum(1 for lane in lanes if (lane in params["eval"]["taught_lanes"]) == (pos == "taught"))
                assert int(cell.trials.iloc[0]) == n_lanes * table1["trials"]
                assert 0.0 <= cell.ci_low.iloc[0] <= cell.success_rate.iloc[0] <= cell.ci_high.iloc[0] <= 1.0
    assert (repo / "reports/report.md").read_text().strip()


def test_second_repro_does_nothing(pipeline):
    repo, _ = pipeline
    start = time.perf_counter()
    seconds, output = repro(repo)
    assert _ran_stages(output) == set(), output
    print(f"no-op dvc repro: {time.perf_counter() - start:.1f} s")
    status = _run([BIN / "dvc", "status"], repo).stdout
    assert "up to date" in status


def test_changing_trial_count_reruns_only_evaluate_validate_ceiling_and_report(pipeline, tmp_path):
    # on a copy, so that the other tests keep the up-to-date repository without a second repro
    repo = tmp_path / "repo"
    shutil.copytree(pipeline[0], repo, symlinks=True)
    params = yaml.safe_load((repo / "params.yaml").read_text())
    trials = params["eval"]["tasks"]["table1"]["trials"]
    _run([sys.executable, "-m", "movgrasp.compose", "experiment=ci", f"eval.tasks.table1.trials={trials + 1}"], repo)
    _, output = repro(repo)
    # the validation trials use the same eval settings on other trial seeds; the ceiling reads eval too
    expected = {"report", "ceiling"} | {f"{stage}@{run}" for stage in ("evaluate", "validate") for run in params["runs"]}
    assert _ran_stages(output) == expected, output


def test_queued_two_experiment_sweep(pipeline):
    repo, _ = pipeline
    _run(["git", "add", "-A"], repo)
    _run(["git", "commit", "-qm", "pipeline outputs", "--allow-empty"], repo)
    dvc = str(BIN / "dvc")
    _run([dvc, "exp", "run", "--queue", "-S", "experiment=ci", "-S", "report.probe.folds=2,3"], repo)
    _run([dvc, "queue", "start", "-j", "1"], repo)
    deadline = time.time() + 600
    while time.time() < deadline:
        status = _run([dvc, "queue", "status"], repo).stdout
        if "Queued" not in status and "Running" not in status:
            break
        time.sleep(3)
    assert status.count("Success") == 2, status
    shown = json.loads(_run([dvc, "exp", "show", "--json"], repo).stdout)
    assert shown  # both experiments are listed with their params and metrics
    _run([dvc, "queue", "stop"], repo, check=False)


def test_hydra_multirun_of_two_training_jobs(pipeline):
    repo, _ = pipeline
    sweep = repo / "sweeps" / "test"
    _run(
        [sys.executable, "-m", "movgrasp.train", "-m", "--config-dir", ".", "--config-name", "params",
         "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", f"hydra.sweep.dir={sweep}",
         "hydra/job_logging=disabled", "hydra/hydra_logging=disabled",
         "method=proposed", "model=lstm,ffn", "train.max_epochs=2"],
        repo,
    )
    for job, model in ((0, "lstm"), (1, "ffn")):
        out = sweep / str(job) / "models" / f"proposed-{model}-s0"
        assert (out / "last.ckpt").is_file() and (out / "metrics.json").is_file()
    # the pipeline's own outputs were not touched by the sweep
    assert json.loads((repo / "models/proposed-lstm-s0/metrics.json").read_text())["epochs"] != 2
