"""The ``report`` stage: Table I, robustness tables, internal-state analysis, figures, report.md.

    python -m movgrasp.report                               # reports/ from results/ and models/
    python -m movgrasp.report report.sweep_dir=sweeps/x     # summarise a Hydra multirun folder

The library is :mod:`movgrasp.analysis.reporting` (config: :mod:`movgrasp.analysis.report_config`);
this module only parses config.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig, OmegaConf

from movgrasp.stage import output_root, run_stage


def report_from_config(cfg: DictConfig) -> dict:
    from movgrasp.analysis.report_config import report_config_from_dict
    from movgrasp.analysis.reporting import build_report
    from movgrasp.errors import ConfigError

    report = OmegaConf.to_container(cfg.report, resolve=True)
    paths = OmegaConf.to_container(cfg.paths, resolve=True) if "paths" in cfg else {}
    if "reports" in paths:
        paths["reports"] = output_root(paths["reports"])
    runs = list(OmegaConf.to_container(cfg.runs, resolve=True)) if cfg.get("runs") else []
    lanes_y = OmegaConf.to_container(cfg.world.lanes, resolve=True) if "world" in cfg else None
    taught_rpms = None
    if "teach" in cfg and "augment" in cfg:
        # The speeds the proposed data stands for: the slow demonstrations' rpm x the augmentation's ratios.
        slow_rpm, ratios = cfg.teach.get("slow_rpm"), cfg.augment.get("proposed", {}).get("speed_ratios")
        if not isinstance(slow_rpm, (int, float)) or ratios is None:
            raise ConfigError("teach.slow_rpm / augment.proposed.speed_ratios: needed for the generalisation maps")
        taught_rpms = [round(float(slow_rpm) * float(r), 4) for r in ratios]
    config = report_config_from_dict(report, paths, runs, lanes_y=lanes_y, taught_rpms=taught_rpms)
    summary = build_report(config)
    print(f"movgrasp report: wrote {len(summary['files'])} files to {config.out_dir}")
    for note in summary["notes"]:
        print(f"movgrasp report: note: {note}")
    return summary


@hydra.main(version_base="1.3", config_path="../../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage("report", lambda: report_from_config(cfg))


if __name__ == "__main__":
    main()
