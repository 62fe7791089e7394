"""Stage ``augment``: teaching logs -> the ``proposed``, ``conventional`` and ``test`` datasets.

Speed and phase augmentation of the paper's section III-A with the grids of IV-B
(``conf/augment/default.yaml``). Reads ``<input_dir>/<source>/*.npz`` (stage ``teach``),
writes ``<output_dir>/<name>.npz`` per dataset, ``<output_dir>/summary.json`` and the
Fig. 2 figure. Every dataset is built and checked before the first file is written::

    python -m movgrasp.augment                                  # compose conf/
    python -m movgrasp.augment --config-dir . --config-name params \\
        hydra.run.dir=. hydra.output_subdir=null hydra/job_logging=disabled hydra/hydra_logging=disabled
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from movgrasp.analysis.augmentation_figure import plot_augmentation
from movgrasp.data.augmentation import AugmentConfig, augment_config_from_dict
from movgrasp.data.building import build_datasets, write_datasets
from movgrasp.data.episode import read_episode
from movgrasp.stage import output_root, run_stage

JOINT_LABELS = ("j1 [rad]", "j2 [rad]", "j3 [rad]", "j4 [rad]", "gripper [m]")


def run_augment(config: AugmentConfig, root: str | Path = ".") -> dict[str, Any]:
    """Build every dataset, draw Fig. 2 from the first ``proposed`` source, write; return the summary.

    Outputs go under ``root`` (a Hydra multirun job's folder; ``.`` otherwise).
    """
    datasets = build_datasets(config)
    if config.figure:
        proposed = datasets["proposed"]
        first = read_episode(Path(config.input_dir) / proposed.meta["sources"][0]["file"],
                             image_shape=tuple(proposed.frames.shape[1:]))
        plot_augmentation(
            first.joints[:, config.figure_joint],
            Path(root) / config.figure,
            speed_ratios=config.proposed.speed_ratios,
            delay_steps=config.proposed.delay_steps,
            fps=config.fps,
            length=config.length,
            crop_delayed_tail=config.crop_delayed_tail,
            ylabel=f"joint {JOINT_LABELS[config.figure_joint]}",
            title=f"Speed and phase augmentation of {proposed.meta['sources'][0]['file']}",
        )
    return write_datasets(datasets, Path(root) / config.output_dir)


def augment_from_config(cfg: DictConfig) -> dict[str, Any]:
    values = OmegaConf.to_container(cfg.augment, resolve=True)
    return run_augment(augment_config_from_dict(values), root=output_root("."))


@hydra.main(version_base="1.3", config_path="../../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    summary = run_stage("augment", lambda: augment_from_config(cfg))
    for name, entry in summary["datasets"].items():
        print(f"augment: {name}: {entry['sequences']} sequences x {entry['length']} steps from {entry['sources']} logs")


if __name__ == "__main__":
    main()
