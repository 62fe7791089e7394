"""Stage ``teach``: raw teaching logs from the scripted operator in the twin (paper Sec. IV-B).

Writes ``<paths.raw>/slow/*.npz`` (3 careful demonstrations at 50 rpm, lanes A, C, E) and
``<paths.raw>/manual/*.npz`` (27 demonstrations taught at 50/75/100 rpm x release delays
0/+10/+20 steps). Run by DVC as ``python -m movgrasp.teach --config-dir . --config-name params``.

``teach.source=hardware robot=hardware`` records the same sets on the real arm by
leader-follower teaching instead (:func:`movgrasp.teleop.leader_follower.teach_on_hardware`)::

    python -m movgrasp.teach teach.source=hardware robot=hardware paths.raw=hardware-raw
"""

from __future__ import annotations

import os

import hydra
from omegaconf import DictConfig, OmegaConf

from movgrasp.stage import output_root, run_stage


def teach_from_config(cfg: DictConfig, keys=None) -> dict:
    """Run the stage on the composed config; ``keys`` replaces the terminal (hardware source)."""
    from tqdm import tqdm

    from movgrasp.teleop.operator import OperatorConfig
    from movgrasp.teleop.record import TeachConfig, teach
    from movgrasp.world.config import WorldConfig

    teach_cfg = TeachConfig.from_dict(OmegaConf.to_container(cfg.teach, resolve=True))
    if teach_cfg.source == "hardware":
        return _teach_on_hardware(cfg, teach_cfg, keys)
    world = WorldConfig.from_dict(OmegaConf.to_container(cfg.world, resolve=True))
    operators = {
        name: OperatorConfig.from_dict(values, f"operator.{name}")
        for name, values in OmegaConf.to_container(cfg.operator, resolve=True).items()
    }
    written = teach(
        teach_cfg,
        world,
        operators,
        progress=lambda specs: tqdm(specs, desc="teach", unit="demo", leave=False),
        root=output_root("."),
    )
    for set_name, paths in written.items():
        print(f"teach: wrote {len(paths)} {set_name} demonstrations")
    _contact_sheet(written["slow"], os.path.join(output_root(cfg.paths.reports), "figures", "teach_demo.png"))
    return written


def _teach_on_hardware(cfg: DictConfig, teach_cfg, keys) -> dict:
    """``teach.source=hardware``: leader-follower teaching with ``cfg.robot`` (``robot=hardware``)."""
    from movgrasp.errors import ConfigError
    from movgrasp.robot.hardware import hardware_config_from_dict
    from movgrasp.teleop.leader_follower import teach_on_hardware

    robot = OmegaConf.to_container(cfg.robot, resolve=True) if "robot" in cfg else {}
    if robot.get("backend") != "hardware":
        raise ConfigError(
            f"teach.source: 'hardware' records on the real arm, but robot.backend is {robot.get('backend')!r}: "
            "add robot=hardware (conf/robot/hardware.yaml)"
        )
    written = teach_on_hardware(teach_cfg, hardware_config_from_dict(robot), keys=keys, root=output_root("."))
    for set_name, paths in written.items():
        print(f"teach: recorded {len(paths)} {set_name} demonstrations on hardware")
    return written


def _contact_sheet(slow: list, path: str) -> None:
    """``teach_demo.png``: frames of the middle slow demonstration (the reach, grasp and return)."""
    from pathlib import Path

    from movgrasp.data.episode import read_episode
    from movgrasp.teleop.figures import contact_sheet

    source = Path(sorted(slow)[len(slow) // 2])
    episode = read_episode(source)
    title = f"{source.name}: lane {episode.meta['lane']}, {episode.meta['belt_rpm']:g} rpm, operator {episode.meta['operator']['name']}"
    contact_sheet(episode.images[:90], path, every=5, title=title)


@hydra.main(version_base="1.3", config_path="../../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage("teach", lambda: teach_from_config(cfg))


if __name__ == "__main__":
    main()
