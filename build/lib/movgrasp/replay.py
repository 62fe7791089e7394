"""Stage ``replay``: every training sequence sent open loop in the twin (the data's ceiling).

Reads ``<paths.datasets>/<name>.npz`` for each name in ``replay.datasets`` and writes
``<paths.results>/replay/replay.csv`` (:data:`movgrasp.rollout.open_loop.REPLAY_COLUMNS`):
one row per sequence and seed, teaching and fresh (``replay.seed_base`` + sequence);
``replay.limit`` replays only each dataset's first sequences (the small config)::

    python -m movgrasp.replay --config-dir . --config-name params hydra.run.dir=. \\
        hydra.output_subdir=null hydra/job_logging=disabled hydra/hydra_logging=disabled
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from movgrasp.stage import output_root, run_stage


def replay_from_config(cfg: DictConfig) -> dict[str, Any]:
    import pandas as pd
    from tqdm import tqdm

    from movgrasp.data.dataset import load_dataset
    from movgrasp.errors import UpstreamMissingError
    from movgrasp.io import write_csv
    from movgrasp.rollout.open_loop import REPLAY_COLUMNS, ReplayConfig, replay_dataset
    from movgrasp.world import WorldConfig

    c = OmegaConf.to_container(cfg, resolve=True)
    replay = ReplayConfig.from_mapping(c.get("replay") or {})
    names, seed_base, limit = replay.datasets, replay.seed_base, replay.limit
    paths = c.get("paths") or {}
    world = WorldConfig.from_dict(c.get("world") or {})
    datasets = {}
    for name in names:
        path = Path(paths.get("datasets", "data/datasets")) / f"{name}.npz"
        if not path.is_file():
            raise UpstreamMissingError(str(path), "augment")
        datasets[name] = load_dataset(path)
    rows: list[dict] = []
    total = sum(len(d) if limit is None else min(limit, len(d)) for d in datasets.values())
    with tqdm(total=total, desc="replay", unit="seq", file=sys.stderr) as bar:
        for name, ds in datasets.items():
            rows += replay_dataset(name, ds, world, seed_base, limit=limit, progress=bar)
    out = Path(output_root(paths.get("results", "results"))) / "replay" / "replay.csv"
    write_csv(out, pd.DataFrame(rows, columns=list(REPLAY_COLUMNS)))
    summary = {name: f"{sum(r['success'] for r in rows if r['dataset'] == name)}/{sum(r['dataset'] == name for r in rows)}"
               for name in datasets}
    print("replay: grasped " + ", ".join(f"{k} {v}" for k, v in summary.items()) + f" -> {out}", file=sys.stderr)
    return summary


@hydra.main(version_base="1.3", config_path="../../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage("replay", lambda: replay_from_config(cfg))


if __name__ == "__main__":
    main()
