"""The ``report`` config (tables, PCA, probe, figures, paths), its reader and its checks."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from movgrasp.analysis import figures as fig
from movgrasp.analysis.generalisation import GeneralisationConfig
from movgrasp.analysis.pca import ProbeConfig
from movgrasp.analysis.tables import TableConfig
from movgrasp.configs import config_from_mapping
from movgrasp.data.augmentation import SPEED_RATIOS
from movgrasp.errors import ConfigError
from movgrasp.vocabulary import CONDITIONS, LANES, TAUGHT_LANES


@dataclass
class PCAConfig:
    """The PCA patterns and which policies are analysed (``report.pca``; paper V-B, V-F)."""

    enabled: bool = True                  # false: skip the PCA, probes and their figures
    source: str = "slow"                  # teach set (folder of paths.raw) the patterns are made from
    speed_ratios: list[float] = field(default_factory=lambda: list(SPEED_RATIOS))  # 50, 75, 100 rpm
    delay_steps: int = 0                  # phase of every pattern
    lanes: list[str] = field(default_factory=lambda: list(TAUGHT_LANES))  # the taught lanes
    base_rpm: float = 50.0                # belt speed of the slow demonstrations (ratio 1)
    length: int = 140                     # steps per pattern (end padded, masked)
    crop_delayed_tail: bool = True        # as augment.crop_delayed_tail
    n_components: int = 3                 # principal components plotted
    include_padding: bool = False         # also use the states at padded steps after a pattern ends
    checkpoint_names: list[str] = field(default_factory=lambda: ["validated.ckpt", "best.ckpt", "last.ckpt"])  # first found is used
    recurrent_kinds: list[str] = field(default_factory=lambda: ["lstm", "gru"])   # pca_lstm.png, at least one required
    feedforward_kinds: list[str] = field(default_factory=lambda: ["ffn", "tdnn"])  # pca_ffn.png


@dataclass
class ReportConfig:
    """The ``report`` stage (``conf/report/default.yaml`` plus ``paths``)."""

    results_dir: str = "results"          # evaluate outputs: <run>/trials.csv
    ensembles_dir: str = "results/ensembles"  # the ensemble stage's outputs: <name>/{validation,table1}/trials.csv
    models_dir: str = "models"            # train outputs: <run>/metrics.csv and checkpoints
    raw_dir: str = "data/raw"             # teach outputs (PCA patterns)
    out_dir: str = "reports"              # where tables/, figures/ and report.md go
    sweep_dir: str | None = None          # summarise every */trials.csv below this folder instead
    runs: list[str] = field(default_factory=list)  # run names expected in results_dir; empty = every subfolder
    taught_lanes: list[str] = field(default_factory=lambda: list(TAUGHT_LANES))
    lanes: list[str] = field(default_factory=lambda: list(LANES))
    fps: float = 10.0                     # control rate [Hz]
    comparison_margin: float = 0.05       # differences below this are read as "about equal"
    design_file: str | None = "conf/design/project.yaml"  # this project's departures from the paper config; null: none listed
    tables: TableConfig = field(default_factory=TableConfig)
    pca: PCAConfig = field(default_factory=PCAConfig)
    probe: ProbeConfig = field(default_factory=ProbeConfig)
    figures: fig.FigureConfig = field(default_factory=fig.FigureConfig)
    generalisation: GeneralisationConfig = field(default_factory=GeneralisationConfig)
    # Set by the stage from the composed config, not in report's yaml (one home each):
    lanes_y: dict[str, float] = field(default_factory=dict)   # world.lanes: centre line [m] of each lane
    taught_rpms: list[float] = field(default_factory=list)    # teach.slow_rpm x augment.proposed.speed_ratios


def check_config(cfg: ReportConfig) -> None:
    """Reject a bad ``report`` config before anything is read (errors name the key)."""
    tc = cfg.tables
    if not 0 < tc.confidence < 1:
        raise ConfigError(f"report.tables.confidence must lie in (0, 1), got {tc.confidence}")

    bad = [c for c in tc.conditions if c not in CONDITIONS]
    if bad or not tc.conditions or len(set(tc.conditions)) != len(tc.conditions):
        raise ConfigError(f"report.tables.conditions: {list(tc.conditions)} must be distinct Table I conditions "
                          f"from {list(CONDITIONS)}")
    bad = [lane for lane in cfg.taught_lanes + cfg.lanes + cfg.pca.lanes if lane not in LANES]
    if bad:
        raise ConfigError(f"report lanes {bad} unknown (allowed: {list(LANES)})")
    if cfg.pca.n_components < 1:
        raise ConfigError(f"report.pca.n_components must be >= 1, got {cfg.pca.n_components}")
    if cfg.figures.filmstrip_frames < 1:
        raise ConfigError(f"report.figures.filmstrip_frames must be >= 1, got {cfg.figures.filmstrip_frames}")
    cfg.generalisation.validate()
    if cfg.probe.cv not in ("grouped", "stratified"):
        raise ConfigError(f"report.probe.cv must be 'grouped' or 'stratified', got {cfg.probe.cv!r}")


# ----------------------------------------------------------------------------- config


#: Keys of the ``report`` group that are set from ``paths``/``runs`` and not in its yaml.
_FROM_PATHS = {"results_dir": "results", "ensembles_dir": "ensembles", "models_dir": "models", "raw_dir": "raw",
               "out_dir": "reports"}


def report_config_from_dict(
    values: dict, paths: dict | None = None, runs: Any = None,
    lanes_y: dict | None = None, taught_rpms: Any = None,
) -> ReportConfig:
    """Build :class:`ReportConfig` from the ``report`` mapping, ``paths`` and the ``runs`` catalogue.

    ``lanes_y`` (``world.lanes``) places positions in metres; ``taught_rpms`` are the speeds the
    training data stands for (``teach.slow_rpm`` x ``augment.proposed.speed_ratios``), outlined on
    the generalisation maps.

    ``report.out_dir`` (null) defaults to ``paths.reports``, or to ``<sweep_dir>/report``
    when a sweep is summarised. Unknown keys are errors naming ``report.<key>``.
    """
    values = {k: v for k, v in (values or {}).items() if not (k in _FROM_PATHS and v is None)}
    paths = dict(paths or {})
    if values.get("sweep_dir") and "out_dir" not in values:
        values["out_dir"] = str(Path(values["sweep_dir"]) / "report")
    for name, path_key in _FROM_PATHS.items():
        if name not in values and path_key in paths:
            values[name] = str(paths[path_key])
    if runs:
        values["runs"] = sorted(runs)
    for key, given in (("lanes_y", lanes_y), ("taught_rpms", taught_rpms)):
        if key in values:
            raise ConfigError(f"report.{key}: set from the composed config, not under report")
        if given is not None:
            values[key] = dict(given) if key == "lanes_y" else [float(v) for v in given]
    cfg = config_from_mapping(ReportConfig, values, "report")
    if cfg.fps <= 0:
        raise ConfigError(f"report.fps must be a positive number [Hz], got {cfg.fps!r}")
    return cfg
