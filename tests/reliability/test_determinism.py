"""Same config -> same bytes: two clean ``dvc repro`` runs of the small config
(``experiment=ci``, via :mod:`movgrasp.smoke`, each in its own scratch repository) give
identical raw logs, datasets, weights and trials.

Raw logs, datasets and trials are compared by the output hashes DVC records in
``dvc.lock``; weights tensor by tensor. Checkpoint *files* still differ byte for byte
(the expected failure below): Lightning's callback paths are stored relative to the run
folder, but torch.save names the archive's root folder after the random temporary file.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from faultkit import stage_env

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
#: Outputs compared byte for byte through dvc.lock.
BYTE_EXACT = ("data/raw", "data/datasets")


def _out_hashes(repo: Path) -> dict[str, str]:
    lock = yaml.safe_load((repo / "dvc.lock").read_text())
    return {out["path"]: out["md5"] for stage in lock["stages"].values() for out in stage.get("outs", [])}


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory) -> tuple[Path, Path]:
    repos = []
    for name in ("a", "b"):
        dest = tmp_path_factory.mktemp(f"determinism_{name}") / "repo"
        done = subprocess.run([sys.executable, "-m", "movgrasp.smoke", "--dest", str(dest)], cwd=REPO,
                              env=stage_env(), capture_output=True, text=True, timeout=3600)
        assert done.returncode == 0, (done.stdout[-3000:], done.stderr[-3000:])
        repos.append(dest)
    return repos[0], repos[1]


def test_two_clean_runs_give_identical_bytes(two_runs):
    a, b = (_out_hashes(r) for r in two_runs)
    assert a.keys() == b.keys()
    compared = [p for p in a if p.startswith(BYTE_EXACT) or p.endswith("/trials.csv")]
    # 3 runs' Table I trials and their validation trials
    assert {"data/raw", "data/datasets"} <= set(compared) and sum(p.endswith("trials.csv") for p in compared) == 6
    differ = sorted(p for p in compared if a[p] != b[p])
    assert not differ, f"outputs differ between two clean runs: {differ}"
    checkpoints = sorted(p for p in a if p.endswith(".ckpt"))
    assert len(checkpoints) == 6
    for rel in checkpoints:
        x, y = (torch.load(r / rel, map_location="cpu", weights_only=True) for r in two_runs)
        assert x["state_dict"].keys() == y["state_dict"].keys()
        assert all(torch.equal(x["state_dict"][k], y["state_dict"][k]) for k in x["state_dict"]), f"{rel}: weights differ"
        assert x["movgrasp"]["epoch"] == y["movgrasp"]["epoch"]


def test_checkpoint_files_do_not_depend_on_the_repository_location(two_runs):
    a, b = (_out_hashes(r) for r in two_runs)
    differ = sorted(p for p in a if p.startswith(("models/", "results/")) and a[p] != b[p])
    assert not differ, f"differ between two locations: {differ}"
