"""The evaluation grid on Ray actors (``eval.executor=ray``) writes the same bytes as in one process.

A private one-machine Ray (``eval.ray_address=local``) with 2 actors runs 20 trials of a real
(tiny, quickly trained) policy in batches of 7; ``trials.csv`` and ``metrics.json`` are
byte-identical to the same evaluation run in this process, one batch after the other.
"""

from __future__ import annotations

import os

import pytest

from movgrasp.errors import ConfigError
from movgrasp.rollout.eval_config import eval_config_from_mapping
from movgrasp.rollout.evaluation import evaluate_policy
from movgrasp.rollout.vector import VectorConfig, run_batches
from test_batch_invariance import RUN, _eval_conf

pytestmark = pytest.mark.slow  # starts a private Ray (~10 s) beside the tiny policy's training


def test_the_grid_on_ray_actors_writes_the_same_bytes_as_in_process(tiny_checkpoint, world, tmp_path, monkeypatch):
    pytest.importorskip("ray")
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    outputs = {}
    for executor, workers, batch_size in (("processes", 0, 1), ("ray", 2, 7)):
        raw = _eval_conf(batch_size, workers)
        raw.update(executor=executor, ray_address="local")
        out = tmp_path / executor
        result = evaluate_policy(tiny_checkpoint, out, eval_config_from_mapping(raw), world, RUN)
        assert len(result.rows) == 20 and result.batches_run == -(-20 // batch_size)
        outputs[executor] = ((out / "trials.csv").read_bytes(), (out / "metrics.json").read_bytes())
    assert outputs["ray"][0] == outputs["processes"][0], "trials.csv on Ray differs from the in-process run"
    assert outputs["ray"][1] == outputs["processes"][1], "metrics.json on Ray differs from the in-process run"
    import ray

    assert not ray.is_initialized()  # the private Ray is shut down after the grid
    assert os.environ.get("MUJOCO_GL")


def test_bad_executor_settings_name_their_key():
    raw = _eval_conf(1, 2)
    raw["executor"] = "threads"
    with pytest.raises(ConfigError, match=r"eval\.executor: 'threads' \(allowed: processes, ray\)"):
        eval_config_from_mapping(raw)
    raw.update(executor="ray", ray_address="")
    with pytest.raises(ConfigError, match=r"eval\.ray_address"):
        eval_config_from_mapping(raw)
    with pytest.raises(ConfigError, match=r"eval\.executor"):
        list(run_batches({0: []}, None, None, None, vector=VectorConfig(executor="slurm")))
