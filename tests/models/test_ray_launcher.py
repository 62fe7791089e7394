"""Hydra multirun on Ray (``hydra/launcher=ray_cluster``, hydra-ray-launcher) against a local Ray
cluster that the test starts with ``ray start --head``, as a lab would start one per machine.

The same two training jobs, launched on Ray and with Hydra's basic (in-process, one job
after the other) launcher, write the same checkpoint and metrics bytes.
"""

from __future__ import annotations

import dataclasses
import os
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import yaml

from movgrasp.models.lightning_module import TrainConfig, TrainerConfig
from tiny_data import tiny_model_config

pytestmark = pytest.mark.slow
ray = pytest.importorskip("ray")
pytest.importorskip("hydra_plugins.hydra_ray_launcher")

BIN = Path(sys.executable).parent
SEEDS = (0, 1)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ray_cluster():
    """``ray start --head`` on this machine: (address, environment); stopped afterwards."""
    # Ray's socket paths must stay short: its own folder under /tmp, not pytest's tmp_path.
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")
    port = _free_port()
    # Ray >= 2.61 authenticates every cluster with a shared token: the head and the launching
    # process get the same one (on a real cluster: `ray get-auth-token --generate`, then the
    # token file on every node).
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "OMP_NUM_THREADS": "1",
           "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(16)}
    start = [str(BIN / "ray"), "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false",
             "--object-store-memory=100000000", f"--temp-dir={temp}", "--disable-usage-stats"]
    done = subprocess.run(start, capture_output=True, text=True, env=env, timeout=180)
    assert done.returncode == 0, done.stdout + done.stderr
    try:
        yield f"127.0.0.1:{port}", env
    finally:
        subprocess.run([str(BIN / "ray"), "stop", "--force"], capture_output=True, env=env, timeout=120)
        shutil.rmtree(temp, ignore_errors=True)


def _multirun(root: Path, datasets_dir: Path, env: dict, *launcher: str) -> tuple[Path, str]:
    models = root / "models"
    params = {
        "seed": 0, "method": "proposed", "model": "lstm",
        "models": {"lstm": tiny_model_config("lstm").to_dict()},
        "train": dataclasses.asdict(TrainConfig(max_epochs=2)),
        "trainer": dataclasses.asdict(TrainerConfig()),
        "paths": {"datasets": str(datasets_dir), "models": str(models)},
    }
    root.mkdir(parents=True)
    (root / "params.yaml").write_text(yaml.safe_dump(params))
    cmd = [sys.executable, "-m", "movgrasp.train", "-m", "--config-dir", str(root), "--config-name", "params",
           f"hydra.sweep.dir={root / 'sweep'}", "hydra/job_logging=disabled", "hydra/hydra_logging=disabled",
           *launcher, f"seed={','.join(map(str, SEEDS))}"]
    done = subprocess.run(cmd, cwd=root, capture_output=True, text=True, env=env, timeout=1800)  # a hang guard only: a loaded 2-core machine took > 600 s
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return models, done.stdout + done.stderr


def test_ray_multirun_writes_the_same_bytes_as_a_local_one(ray_cluster, datasets_dir, tmp_path):
    address, env = ray_cluster
    on_ray, ray_output = _multirun(tmp_path / "ray", datasets_dir, env, "hydra/launcher=ray_cluster",
                                   f"hydra.launcher.ray.init.address={address}")
    local, _ = _multirun(tmp_path / "local", datasets_dir, env, "hydra/launcher=basic")
    for seed in SEEDS:
        run = f"proposed-lstm-s{seed}"
        for name in ("last.ckpt", "best.ckpt", "metrics.csv"):
            assert (on_ray / run / name).read_bytes() == (local / run / name).read_bytes(), f"{run}/{name} differs"
    # the jobs ran in the cluster's worker processes (Ray forwards their output with this prefix)
    assert "(_run_job pid=" in ray_output, ray_output[-3000:]
