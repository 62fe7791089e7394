"""studies/batched_render.py: a lock-step batch's frames drawn in one pass, beside each env's own."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from movgrasp.world.env import ConveyorGraspEnv

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("batched_render_study", ROOT / "studies" / "batched_render.py")
study = importlib.util.module_from_spec(spec)
spec.loader.exec_module(study)


def test_one_pass_puts_each_env_in_its_own_tile():
    # Five envs on a 2-column grid (the last row half empty): each tile is that env's own
    # camera view to within one intensity level, and a wrong tile would be far off (the
    # scenes differ: lanes A/B, different seeds).
    envs = [ConveyorGraspEnv() for _ in range(5)]
    try:
        for i, env in enumerate(envs):
            env.reset(seed=i, options={"lane": "AB"[i % 2]})
        own = [env.render() for env in envs]
        batch = study.OnePassRenderer(envs, cols=2)
        frames = batch.render()
        batch.close()
    finally:
        for env in envs:
            env.close()
    assert [f.shape for f in frames] == [o.shape for o in own]
    for i, frame in enumerate(frames):
        assert np.abs(frame.astype(int) - own[i].astype(int)).max() <= 1
        other = own[(i + 1) % len(own)]
        assert np.abs(frame.astype(int) - other.astype(int)).max() > 10


def test_compare_reports_counts_and_times():
    r = study.compare(envs_n=2, cols=2, steps=1, repeats=1, rounds=1)
    assert r["frames"] == 2 and 0 <= r["identical"] <= 2
    assert r["max_difference"] <= 1
    assert r["own_s"] > 0 and r["one_pass_s"] > 0
