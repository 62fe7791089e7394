"""The paper's Fig. 2: speed and phase augmentation of one joint (section III-A).

Panel (a) overlays the original signal and its down-sampled copies (speed ratios 1.5
and 2 in the paper); panels (b1)... show, for each ratio from fastest to slowest, the
copies shifted by each delay. The curves are computed with the augmentation code
itself (:func:`movgrasp.data.augmentation.augmentation_grid`), so the figure shows what
the datasets hold. Real steps are drawn solid, the end padding dotted.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from movgrasp.data.augmentation import SPEED_RATIOS, augmentation_grid
from movgrasp.errors import ConfigError
from movgrasp.io import atomic_path


def plot_augmentation(
    signal: np.ndarray,
    path: str | Path,
    speed_ratios: Sequence[float] = SPEED_RATIOS,
    delay_steps: Sequence[int] = (0, 10, 20),
    fps: float = 10.0,
    length: int | None = None,
    crop_delayed_tail: bool = True,
    ylabel: str = "joint angle [rad]",
    title: str = "Speed and phase augmentation",
    dpi: int = 120,
) -> Path:
    """Draw Fig. 2 for a 1-D ``signal`` (one joint over time) and write it to ``path`` (PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    signal = np.asarray(signal, dtype=np.float64)
    if signal.ndim != 1:
        raise ConfigError(f"augmentation figure: the signal must be 1-D [T], got shape {signal.shape}")
    grid = augmentation_grid([len(signal)], speed_ratios, delay_steps, length, crop_delayed_tail)
    ratios = list(dict.fromkeys(e.speed_ratio for e in grid))
    delays = list(dict.fromkeys(e.delay_steps for e in grid))
    by_key = {(e.speed_ratio, e.delay_steps): e for e in grid}
    t = np.arange(len(grid[0].steps)) / fps
    ratio_colors = dict(zip(sorted(ratios), ["black", "tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange"]))
    delay_styles = ["-", "--", "-.", ":"]

    n_cols = len(ratios)
    fig = Figure(figsize=(max(4.0 * n_cols, 8.0), 7.0), layout="constrained")
    FigureCanvasAgg(fig)
    gs = fig.add_gridspec(2, n_cols)
    ax_a = fig.add_subplot(gs[0, :])
    zero = delays[0] if 0 not in delays else 0
    for r in sorted(ratios):
        e = by_key[(r, zero)]
        label = "original (×1)" if r == 1 else f"×{r:g} speed"
        _draw(ax_a, t, signal[e.steps], e.mask, ratio_colors[r], "-", label)
    ax_a.plot([], [], color="gray", linestyle=":", linewidth=0.8, label="end padding (mask False)")
    ax_a.set_title(f"(a) speed: down-sampling (delay {zero:+d} steps)")
    _label(ax_a, ylabel, fps)

    for j, r in enumerate(sorted(ratios, reverse=True)):
        ax = fig.add_subplot(gs[1, j], sharey=ax_a)
        for k, d in enumerate(delays):
            e = by_key[(r, d)]
            _draw(ax, t, signal[e.steps], e.mask, ratio_colors[r], delay_styles[k % len(delay_styles)], f"delay {d:+d} steps")
        ax.set_title(f"(b{j + 1}) phase at ×{r:g} speed")
        _label(ax, ylabel, fps)
    fig.suptitle(title)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png", metadata={"Software": None})
    return path


def _draw(ax, t, y, mask, color, style, label) -> None:
    n = int(mask.sum())
    ax.plot(t[:n], y[:n], color=color, linestyle=style, linewidth=1.6, label=label)
    if n < len(t):
        ax.plot(t[n - 1 :], y[n - 1 :], color=color, linestyle=":", linewidth=0.8, alpha=0.6)


def _label(ax, ylabel: str, fps: float) -> None:
    ax.set_xlabel(f"time [s] (step / {fps:g} Hz)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
