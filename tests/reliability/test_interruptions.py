"""Interrupted stages, killed as real subprocesses: training and evaluation resume to the
same result as an uninterrupted run; a killed ``augment`` leaves no half-written dataset."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
import torch
import yaml

from faultkit import (
    run_stage_cli,
    scratch_paths,
    sha256,
    stage_cmd,
    stage_env,
    train_params,
    write_checkpoint,
    write_datasets,
    write_raw,
)

pytestmark = pytest.mark.slow

EPOCHS = 30
RUN_DIR = "proposed-lstm-s0"


def _wait_then_kill(proc: subprocess.Popen, ready, sig: int, timeout: float = 50.0) -> None:
    """Send ``sig`` once ``ready()`` holds; fail if the process ended first."""
    deadline = time.monotonic() + timeout
    while not ready():
        assert proc.poll() is None, f"the stage finished before it could be interrupted: {proc.stderr.read()[-1500:]}"
        assert time.monotonic() < deadline, "the stage never reached the point to interrupt"
        time.sleep(0.005)
    proc.send_signal(sig)
    proc.wait(timeout=30)
    assert proc.returncode != 0


def _epoch(path: Path) -> int:
    try:
        return int(torch.load(path, map_location="cpu", weights_only=True)["movgrasp"]["epoch"])
    except (FileNotFoundError, RuntimeError, EOFError, KeyError):
        return -1


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, map_location="cpu", weights_only=True)["state_dict"]


def _train_setup(root: Path) -> Path:
    datasets = write_datasets(root / "datasets")
    (root / "params.yaml").write_text(yaml.safe_dump(train_params(datasets, root / "models", EPOCHS)))
    return root


@pytest.fixture(scope="module")
def reference_training(tmp_path_factory) -> Path:
    root = _train_setup(tmp_path_factory.mktemp("train_reference"))
    done = run_stage_cli("train", root, config_dir=root, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return root / "models" / RUN_DIR


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_killed_training_resumes_to_the_same_weights(tmp_path, reference_training, sig):
    root = _train_setup(tmp_path)
    last = root / "models" / RUN_DIR / "last.ckpt"
    proc = subprocess.Popen(stage_cmd("train", config_dir=root), cwd=root, env=stage_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _wait_then_kill(proc, lambda: _epoch(last) >= 3, sig)
    if sig == signal.SIGTERM:  # stopped cleanly: one line, non-zero exit, no metrics.json
        lines = proc.stderr.read().strip().splitlines()
        assert proc.returncode == 2 and lines[-1].startswith("movgrasp train: error: ") and "SIGTERM" in lines[-1]
        assert not (last.parent / "metrics.json").exists()
    stopped_at = _epoch(last)
    assert 3 <= stopped_at < EPOCHS - 1, stopped_at  # interrupted mid-run, a checkpoint left
    if sig == signal.SIGTERM:  # a clean stop finishes or removes its temporary files
        left = [p.name for p in last.parent.iterdir() if p.name.startswith(".")]
        assert not left, f"a temporary checkpoint was left: {left}"
    # A SIGKILL may land inside a write and leave that write's hidden temporary (.last.ckpt.*):
    # nothing can remove it, and it is never read. last.ckpt itself loaded above (_epoch), whole.
    done = run_stage_cli("train", root, config_dir=root, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert _epoch(last) == EPOCHS - 1
    a, b = _weights(reference_training / "last.ckpt"), _weights(last)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), "resumed weights differ"


# --------------------------------------------------------------------------- evaluate

EVAL = ("method=proposed", "model=lstm", "seed=0", "eval.workers=0", "eval.batch_size=1", "eval.record_images=false",
        "eval.run_tasks=[table1]", "eval.tasks.table1.conditions=[fixed-50,fixed-100]",
        "eval.tasks.table1.lanes=[A,B,C]", "eval.tasks.table1.trials=1", "eval.tasks.table1.episode_steps=30")


def _eval_setup(root: Path, checkpoint: Path) -> Path:
    target = root / "models" / RUN_DIR / "best.ckpt"
    target.parent.mkdir(parents=True)
    shutil.copy(checkpoint, target)
    return root


def test_killed_evaluation_resumes_to_the_same_trials(tmp_path):
    checkpoint = write_checkpoint(tmp_path / "policy.ckpt")
    ref = _eval_setup(tmp_path / "reference", checkpoint)
    done = run_stage_cli("evaluate", ref, *scratch_paths(ref), *EVAL, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    reference = ref / "results" / RUN_DIR

    root = _eval_setup(tmp_path / "killed", checkpoint)
    out = root / "results" / RUN_DIR
    proc = subprocess.Popen(stage_cmd("evaluate", *scratch_paths(root), *EVAL), cwd=root, env=stage_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _wait_then_kill(proc, lambda: len(list((out / ".partial").glob("*.json"))) >= 2, signal.SIGKILL)
    assert not (out / "trials.csv").exists(), "a killed evaluation left a trials.csv"
    done = run_stage_cli("evaluate", root, *scratch_paths(root), *EVAL, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "batches resumed" in done.stderr and " 0 of " not in done.stderr
    assert (out / "trials.csv").read_bytes() == (reference / "trials.csv").read_bytes()
    assert (out / "metrics.json").read_bytes() == (reference / "metrics.json").read_bytes()
    assert not (out / ".partial").exists()


# --------------------------------------------------------------------------- augment

AUGMENT = ("augment.length=140", "augment.figure=null")
OUTPUTS = ("proposed.npz", "conventional.npz", "test.npz", "summary.json")


def test_killed_augment_leaves_no_half_written_dataset(tmp_path):
    from movgrasp.data.dataset import load_dataset
    from movgrasp.errors import DataFormatError

    ref = tmp_path / "reference"
    write_raw(ref / "raw", slow=3, manual=3, steps=140)
    done = run_stage_cli("augment", ref, *scratch_paths(ref), *AUGMENT)
    assert done.returncode == 0, done.stderr[-2000:]
    expected = {name: sha256(ref / "datasets" / name) for name in OUTPUTS}

    root = tmp_path / "killed"
    shutil.copytree(ref / "raw", root / "raw")
    out = root / "datasets"
    proc = subprocess.Popen(stage_cmd("augment", *scratch_paths(root), *AUGMENT), cwd=root, env=stage_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    # Kill while the first dataset is being written (its temporary file exists).
    _wait_then_kill(proc, lambda: out.is_dir() and any(p.name.startswith(".") for p in os.scandir(out)), signal.SIGKILL)
    for entry in out.iterdir():
        if entry.name in OUTPUTS:  # a file under an output name is complete and valid
            assert sha256(entry) == expected[entry.name]
            if entry.suffix == ".npz":
                load_dataset(entry)
        else:  # anything else is a hidden temporary file that no reader takes for a dataset
            assert entry.name.startswith("."), entry.name
    assert not (out / "summary.json").exists()
    done = run_stage_cli("augment", root, *scratch_paths(root), *AUGMENT)
    assert done.returncode == 0, done.stderr[-2000:]
    assert {name: sha256(out / name) for name in OUTPUTS} == expected
    del DataFormatError


def test_killed_teach_between_the_sets_leaves_both_old_sets(tmp_path):
    # Issue 16 item 4: killed once the manual set has its first file (the slow set fully
    # taught), teach must not leave a new slow/ beside the old manual/.
    root = tmp_path / "killed"
    raw = root / "raw"
    for set_name in ("slow", "manual"):
        (raw / set_name).mkdir(parents=True)
        (raw / set_name / "old.npz").write_bytes(b"earlier " + set_name.encode())
    overrides = ("teach.slow_lanes=[C]", "teach.manual_limit=3")
    proc = subprocess.Popen(stage_cmd("teach", *scratch_paths(root), *overrides), cwd=root, env=stage_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def manual_started() -> bool:
        return any(p.suffix == ".npz" and not p.name.startswith(".")
                   for d in raw.glob(".manual.*") if d.is_dir() for p in d.iterdir())

    _wait_then_kill(proc, manual_started, signal.SIGKILL, timeout=120.0)
    for set_name in ("slow", "manual"):
        assert [p.name for p in (raw / set_name).iterdir()] == ["old.npz"]
        assert (raw / set_name / "old.npz").read_bytes() == b"earlier " + set_name.encode()
    assert all(p.name.startswith(".") for p in raw.iterdir() if p.name not in ("slow", "manual"))
    done = run_stage_cli("teach", root, *scratch_paths(root), *overrides, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert [p.name for p in (raw / "slow").iterdir()] == ["slow_00_C_050rpm_d00.npz"]
    assert len(list((raw / "manual").iterdir())) == 3
