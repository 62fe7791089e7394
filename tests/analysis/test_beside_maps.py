"""studies/beside_maps.py: a sweep's generalisation maps beside the repro's runs and the ceiling."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from PIL import Image

from .synthetic import trial_rows, write_trials

ROOT = Path(__file__).resolve().parents[2]
CONDITIONS = [f"fixed-{r}" for r in (50, 100, 150)]


def generalisation(method, seed, rate):
    return trial_rows(method, "lstm", seed, lambda c, lane: rate(int(c[6:])), trials_per_cell=2,
                      task="generalisation", conditions=CONDITIONS)


def test_the_sweep_is_drawn_beside_the_repro_and_the_ceiling(tmp_path):
    repro, sweep = tmp_path / "repro", tmp_path / "sweep"
    (repro / "conf" / "world").mkdir(parents=True)
    shutil.copy(ROOT / "conf" / "world" / "default.yaml", repro / "conf" / "world" / "default.yaml")
    for seed in (0, 1):
        run = f"proposed-lstm-s{seed}"
        write_trials(repro / "results" / run / "trials.csv", generalisation("proposed", seed, lambda rpm: rpm <= 100))
        write_trials(sweep / str(seed) / "results" / run / "trials.csv", generalisation("proposed", seed, lambda rpm: 1.0))
    write_trials(repro / "results" / "ceiling" / "trials.csv", generalisation("ideal", 0, lambda rpm: 1.0))
    out = tmp_path / "figures" / "beside"
    done = subprocess.run(
        [sys.executable, str(ROOT / "studies" / "beside_maps.py"), "--repro", str(repro), "--sweep", str(sweep),
         "--label", "ratios 1-3", "--out", str(out)],
        capture_output=True, text=True, env={"PYTHONPATH": str(ROOT / "src"), "MPLBACKEND": "Agg", "PATH": ""})
    assert done.returncode == 0, done.stderr
    for suffix in ("_maps.png", "_curves.png"):
        assert Image.open(f"{out}{suffix}").size[0] > 400
    table = {tuple(line.split(" | ")[:2]): line for line in done.stdout.splitlines() if line.startswith("| proposed")}
    # The repro's runs grasp at 50 and 100 rpm only, the sweep's at every speed (3 lanes taught x 2 seeds x 2 trials).
    assert "| taught | 12/12 | 12/12 | 0/12 |" in table[("| proposed-lstm (paper ratios 1-2)", "taught")]
    assert "| taught | 12/12 | 12/12 | 12/12 |" in table[("| proposed-lstm (ratios 1-3)", "taught")]


def test_a_missing_input_is_one_line(tmp_path):
    write_trials(tmp_path / "sweep" / "0" / "results" / "proposed-lstm-s0" / "trials.csv", generalisation("proposed", 0, lambda rpm: 1.0))
    done = subprocess.run(
        [sys.executable, str(ROOT / "studies" / "beside_maps.py"), "--repro", str(tmp_path), "--sweep", str(tmp_path / "sweep"),
         "--label", "x", "--out", str(tmp_path / "o")],
        capture_output=True, text=True, env={"PYTHONPATH": str(ROOT / "src"), "PATH": ""})
    assert done.returncode != 0 and done.stderr.strip() == f"{tmp_path / 'conf' / 'world' / 'default.yaml'}: missing (the repro's world config, ceiling and the sweep's runs are compared)"
    empty = subprocess.run(
        [sys.executable, str(ROOT / "studies" / "beside_maps.py"), "--repro", str(tmp_path), "--sweep", str(tmp_path / "nothing"),
         "--label", "x", "--out", str(tmp_path / "o")],
        capture_output=True, text=True, env={"PYTHONPATH": str(ROOT / "src"), "PATH": ""})
    assert empty.returncode != 0 and empty.stderr.strip() == f"{tmp_path / 'nothing'}: no <job>/results/<run>/trials.csv"
