"""Figures of the report (paper Fig. 5 and Fig. 7, plus ours).

Every function takes plain arrays or tables, draws with matplotlib's Agg backend and
writes one PNG atomically (:func:`movgrasp.io.atomic_path`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from movgrasp.analysis.pca import PCAResult, StateSummary  # noqa: E402
from movgrasp.io import atomic_path  # noqa: E402

#: Marker per speed (in order of increasing speed) and colour per lane, as in the paper's
#: Fig. 5 legend (shape = speed, colour = position: blue, red, green).
SPEED_MARKERS: tuple[str, ...] = ("o", "^", "s", "D", "v", "P")
LANE_COLOURS: dict[str, str] = {"A": "tab:blue", "B": "tab:purple", "C": "tab:red", "D": "tab:orange", "E": "tab:green"}


@dataclass
class FigureConfig:
    """Figure settings (``report.figures``)."""

    dpi: int = 150                    # PNG resolution
    marker_every: int = 10            # PCA plots: one marker every this many steps
    filmstrip_frames: int = 8         # frames shown in the filmstrip
    filmstrip_condition: str = "fixed-100"  # the preferred belt condition of the filmstrip trial
    fps: float = 10.0                 # control rate, to label time axes in seconds


def _save(fig, path: str | Path, dpi: int) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)


@dataclass
class PCAPanel:
    """One policy's PCA trajectories for :func:`plot_pca`."""

    title: str
    result: PCAResult
    speed_labels: Sequence[str]   # per sequence, e.g. "50 rpm"
    lane_labels: Sequence[str]    # per sequence, e.g. "A"
    mask: np.ndarray              # bool [N, T]


def plot_pca(panels: Sequence[PCAPanel], path: str | Path, title: str, cfg: FigureConfig) -> None:
    """3-D PCA trajectories side by side (paper Fig. 5 / Fig. 7): marker = speed, colour = lane, "S" = start."""
    speeds = list(dict.fromkeys(s for p in panels for s in p.speed_labels))
    lanes = sorted(dict.fromkeys(lane for p in panels for lane in p.lane_labels))
    marker = {s: SPEED_MARKERS[i % len(SPEED_MARKERS)] for i, s in enumerate(speeds)}
    fig = plt.figure(figsize=(5.2 * len(panels) + 1.6, 5.0))
    for k, panel in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1, projection="3d")
        proj = panel.result.projected
        dims = proj.shape[2]
        for i in range(proj.shape[0]):
            valid = panel.mask[i]
            pts = proj[i, valid]
            if dims < 3:
                pts = np.concatenate([pts, np.zeros((len(pts), 3 - dims))], axis=1)
            colour = LANE_COLOURS.get(panel.lane_labels[i], "black")
            ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], color=colour, linewidth=0.7, alpha=0.6,
                    marker=marker[panel.speed_labels[i]], markevery=cfg.marker_every, markersize=4.5)
        start = np.nanmean(proj[:, 0, :], axis=0)
        start = np.concatenate([start, np.zeros(3 - dims)]) if dims < 3 else start
        ax.scatter(*start[:3], color="black", s=25, depthshade=False)
        ax.text(*start[:3], "  S", fontsize=12, fontweight="bold", color="black")
        ratio = panel.result.explained_variance_ratio
        for axis, setter in enumerate((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel)):
            share = f" ({100 * ratio[axis]:.1f} %)" if axis < len(ratio) else ""
            setter(f"PC{axis + 1}{share}", fontsize=9, labelpad=4)
        ax.tick_params(labelsize=7)
        ax.set_title(panel.title, fontsize=11)
    handles = [Line2D([], [], linestyle="", marker=marker[s], color="dimgray", markersize=7, label=s) for s in speeds]
    handles += [Line2D([], [], color=LANE_COLOURS.get(lane, "black"), linewidth=3, label=f"lane {lane}") for lane in lanes]
    fig.legend(handles=handles, loc="center right", title="speed / position", fontsize=9, title_fontsize=9, frameon=False)
    fig.suptitle(title, fontsize=12)
    fig.subplots_adjust(left=0.0, right=1.0 - 1.5 / fig.get_figwidth(), wspace=0.15)
    _save(fig, path, cfg.dpi)


def plot_probe_accuracy(summaries: Mapping[str, StateSummary], path: str | Path, cfg: FigureConfig) -> None:
    """Probe accuracy over time for speed and lane, one line per policy, chance dashed."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True, sharex=True)
    styles = ["-", "--", "-.", ":"]
    for k, (name, summary) in enumerate(summaries.items()):
        for ax, curve in zip(axes, (summary.probe_speed, summary.probe_lane)):
            time = np.arange(len(curve)) / cfg.fps
            ax.plot(time, curve, linestyle=styles[(k // 10) % len(styles)], linewidth=1.4, label=name)
    chance = [(next(iter(summaries.values())).chance_speed if summaries else math.nan),
              (next(iter(summaries.values())).chance_lane if summaries else math.nan)]
    for ax, what, level in zip(axes, ("speed", "lane"), chance):
        ax.axhline(level, color="gray", linestyle=":", linewidth=1.2, label="chance")
        ax.set_title(f"decoding {what} (held out: each {'lane' if what == 'speed' else 'speed'} in turn)", fontsize=10)
        ax.set_xlabel("time [s] (drawn while every class has a pattern)")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("probe accuracy")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=9, frameon=False)
    fig.tight_layout()
    _save(fig, path, cfg.dpi)


def plot_success_heatmaps(grids: Mapping[str, np.ndarray], lanes: Sequence[str], conditions: Sequence[str],
                          taught_lanes: Sequence[str], path: str | Path, cfg: FigureConfig) -> None:
    """Success rate per lane x condition, one panel per policy, annotated in %."""
    n = max(1, len(grids))
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.0 * cols, 2.9 * rows + 0.6), squeeze=False)
    image = None
    for ax, (name, grid) in zip(axes.flat, grids.items()):
        image = ax.imshow(grid, vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                value = grid[i, j]
                text = "–" if np.isnan(value) else f"{100 * value:.0f}"
                dark = not np.isnan(value) and (value < 0.2 or value > 0.85)
                ax.text(j, i, text, ha="center", va="center", fontsize=8, color="white" if dark else "black")
        ax.set_xticks(range(len(conditions)), [c.replace("fixed-", "") .replace("step-", "") for c in conditions],
                      rotation=45, ha="right", fontsize=8)
        ax.set_yticks(range(len(lanes)), [f"{lane} ({'taught' if lane in taught_lanes else 'untaught'})" for lane in lanes],
                      fontsize=8)
        ax.set_title(name, fontsize=10)
    for ax in list(axes.flat)[len(grids):]:
        ax.axis("off")
    fig.tight_layout()
    if image is not None:
        bar = fig.colorbar(image, ax=axes.ravel().tolist(), fraction=0.025, pad=0.02)
        bar.set_label("success rate")
    fig.suptitle("Success rate [%] per lane and belt condition (fixed rpm, step a-b, random)", fontsize=11, y=1.02)
    _save(fig, path, cfg.dpi)


def read_metrics(path: str | Path) -> pd.DataFrame:
    """A Lightning ``CSVLogger`` ``metrics.csv`` reduced to one line per epoch (last logged value per column)."""
    from movgrasp.errors import DataFormatError

    path = Path(path)
    try:
        frame = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataFormatError(f"{path}: not a readable metrics CSV ({' '.join(str(exc).split())})") from None
    if "epoch" not in frame.columns:
        raise DataFormatError(f"{path}: no 'epoch' column (expected a Lightning CSVLogger metrics.csv)")
    losses = [c for c in frame.columns if "loss" in c]
    if not losses:
        raise DataFormatError(f"{path}: no loss column (expected train_loss / val_loss)")
    frame = frame.dropna(subset=["epoch"])
    per_epoch = frame.groupby("epoch")[losses].agg(lambda s: s.dropna().iloc[-1] if s.notna().any() else np.nan)
    return per_epoch.reset_index()


def plot_training_curves(curves: Mapping[str, pd.DataFrame], path: str | Path, cfg: FigureConfig,
                         columns: Sequence[str] = ("train_loss", "val_loss")) -> None:
    """Loss per epoch for each run: one panel per loss column, log scale."""
    fig, axes = plt.subplots(1, len(columns), figsize=(5.5 * len(columns) + 2.0, 3.8), squeeze=False)
    for ax, column in zip(axes[0], columns):
        for name, frame in curves.items():
            match = column if column in frame.columns else next((c for c in frame.columns if c.startswith(column)), None)
            if match is None or frame[match].notna().sum() == 0:
                continue
            ax.plot(frame["epoch"], frame[match], linewidth=1.3, label=name)
        ax.set_yscale("log")
        ax.set_xlabel("epoch")
        ax.set_ylabel(column.replace("_", " "))
        ax.set_title(column.replace("_", " "), fontsize=10)
        ax.grid(alpha=0.3, which="both")
    handles, labels = axes[0][0].get_legend_handles_labels()
    if not handles and len(columns) > 1:
        handles, labels = axes[0][1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8, frameon=False)
    fig.tight_layout()
    _save(fig, path, cfg.dpi)


def plot_filmstrip(images: np.ndarray, caption: str, path: str | Path, cfg: FigureConfig,
                   last_step: int | None = None) -> None:
    """Evenly spaced camera frames of one trial, each labelled with its time."""
    steps = len(images) if last_step is None else min(len(images), last_step + 1)
    picks = np.unique(np.linspace(0, steps - 1, cfg.filmstrip_frames).round().astype(int))
    cols = min(4, len(picks))
    rows = math.ceil(len(picks) / cols)
    height, width = images.shape[1:3]
    fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 3.0 * rows * height / width + 0.5 * rows + 0.4),
                             squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, step in zip(axes.flat, picks):
        ax.imshow(images[step], interpolation="nearest")
        ax.set_title(f"t = {step / cfg.fps:.1f} s", fontsize=9)
    fig.suptitle(caption, fontsize=10)
    fig.tight_layout()
    _save(fig, path, cfg.dpi)


def plot_placeholder(path: str | Path, message: str, cfg: FigureConfig) -> None:
    """A small figure that says why a figure could not be drawn (keeps declared outputs present)."""
    fig = plt.figure(figsize=(6, 1.6))
    fig.text(0.5, 0.5, message, ha="center", va="center", fontsize=10, wrap=True)
    _save(fig, path, cfg.dpi)
