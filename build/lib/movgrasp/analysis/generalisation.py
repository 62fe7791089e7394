"""Success over continuous belt speed and start position: the ``generalisation`` task (beyond the paper).

The paper tests five fixed speeds and five lanes; the ``generalisation`` task
(``conf/eval/default.yaml``) runs fixed speeds 30-150 rpm x positions in metres from lane A to
lane E. This module turns its trials (a policy's, pooled over its seeds, and the ideal
controller's from the ``ceiling`` stage) into

* a table per policy, belt speed and start position (``cell_table``) and per policy, speed and
  taught/untaught positions (``curve_table``), with Wilson intervals;
* heat maps rpm x position of the success rate, one per policy beside the ceiling, the taught
  conditions (taught lanes x the augmented speeds) outlined (:func:`plot_maps`);
* success against rpm at taught and untaught positions with Wilson bands (:func:`plot_curves`);
* the reading: per policy, the rpm range where success stays at or above ``threshold`` at taught
  and at untaught positions, against the taught range (:func:`success_range`, :func:`reading_lines`).

Only ``fixed-<rpm>`` conditions are mapped (the task's); positions are the ``lane`` column's
metres, or a lane letter's centre line (``world.lanes``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from movgrasp.analysis.stats import wilson_interval
from movgrasp.errors import ConfigError
from movgrasp.vocabulary import condition_rpms

#: Policy label of the ideal controller's trials (the ``ceiling`` stage's method and model).
CEILING_LABEL = "ceiling (ideal controller)"
CELL_COLUMNS: tuple[str, ...] = ("policy", "rpm", "position_m", "positions", "successes", "trials", "success_rate")
CURVE_COLUMNS: tuple[str, ...] = ("policy", "rpm", "positions", "successes", "trials", "success_rate", "ci_low", "ci_high")


@dataclass
class GeneralisationConfig:
    """``report.generalisation``: which task is mapped and where the reading draws its line."""

    task: str = "generalisation"   # the trials' task value that feeds the maps and curves
    threshold: float = 0.5         # the reading: the rpm range where success stays >= this

    def validate(self) -> "GeneralisationConfig":
        if not 0 < self.threshold <= 1:
            raise ConfigError(f"report.generalisation.threshold must lie in (0, 1], got {self.threshold!r}")
        return self


def _rpm(condition: str) -> float | None:
    parsed = condition_rpms(condition)
    return parsed[1][0] if parsed is not None and parsed[0] == "fixed" else None


def _position(lane: str, lanes_y: Mapping[str, float]) -> float:
    return float(lanes_y[lane]) if lane in lanes_y else float(lane)


def task_trials(trials: pd.DataFrame, task: str, lanes_y: Mapping[str, float], ceiling: pd.DataFrame | None = None) -> pd.DataFrame:
    """The fixed-speed trials of ``task`` with ``policy`` (``<method>-<model>``, seeds pooled; the
    ceiling's rows :data:`CEILING_LABEL`), ``rpm`` and ``position_m`` columns."""
    parts = []
    for frame, ideal in ((trials, False), (ceiling, True)):
        if frame is None or frame.empty:
            continue
        rows = frame[frame["task"] == task].copy()
        rows["rpm"] = rows["condition"].map(_rpm)
        rows = rows[rows["rpm"].notna()]
        rows["policy"] = CEILING_LABEL if ideal else rows["method"] + "-" + rows["model"]
        rows["position_m"] = rows["lane"].map(lambda lane: _position(lane, lanes_y))
        parts.append(rows)
    if not parts:
        return pd.DataFrame(columns=["policy", "rpm", "position_m", "positions", "success"])
    return pd.concat(parts, ignore_index=True)


def _policy_order(policies: Sequence[str], primary_model: str) -> list[str]:
    # The primary model's proposed then conventional, then the others, the ceiling last.
    def key(name: str) -> tuple:
        method, _, model = name.partition("-")
        return (name == CEILING_LABEL, model != primary_model, method != "proposed", name)

    return sorted(dict.fromkeys(policies), key=key)


def cell_table(rows: pd.DataFrame, primary_model: str = "lstm") -> pd.DataFrame:
    """Success per policy, rpm and position (the maps' cells)."""
    if rows.empty:
        return pd.DataFrame(columns=list(CELL_COLUMNS))
    g = rows.groupby(["policy", "rpm", "position_m", "positions"])["success"].agg(["sum", "count"]).reset_index()
    g = g.rename(columns={"sum": "successes", "count": "trials"})
    g["success_rate"] = g["successes"] / g["trials"]
    order = {p: i for i, p in enumerate(_policy_order(g["policy"], primary_model))}
    g = g.sort_values(["policy", "position_m", "rpm"], key=lambda s: s.map(order) if s.name == "policy" else s)
    return g[list(CELL_COLUMNS)].reset_index(drop=True)


def curve_table(rows: pd.DataFrame, confidence: float = 0.95, primary_model: str = "lstm") -> pd.DataFrame:
    """Success per policy, rpm and taught/untaught positions, with Wilson intervals (the curves)."""
    if rows.empty:
        return pd.DataFrame(columns=list(CURVE_COLUMNS))
    g = rows.groupby(["policy", "rpm", "positions"])["success"].agg(["sum", "count"]).reset_index()
    g = g.rename(columns={"sum": "successes", "count": "trials"})
    g["success_rate"] = g["successes"] / g["trials"]
    bounds = [wilson_interval(int(s), int(n), confidence) for s, n in zip(g["successes"], g["trials"])]
    g["ci_low"] = [b[0] for b in bounds]
    g["ci_high"] = [b[1] for b in bounds]
    order = {p: i for i, p in enumerate(_policy_order(g["policy"], primary_model))}
    g = g.sort_values(["policy", "positions", "rpm"], key=lambda s: s.map(order) if s.name == "policy" else s)
    return g[list(CURVE_COLUMNS)].reset_index(drop=True)


def success_range(curve: pd.DataFrame, threshold: float, taught_rpms: Sequence[float]) -> tuple[float, float] | None:
    """The rpm range [low, high] over which success stays >= ``threshold``: the longest run of
    consecutive tested speeds that all reach it, the one overlapping the taught speeds first
    (``curve``: one policy's and one positions group's rows of :func:`curve_table`). None: no speed reaches it."""
    curve = curve.sort_values("rpm")
    rpms, ok = curve["rpm"].to_numpy(float), (curve["success_rate"].to_numpy(float) >= threshold)
    runs, start = [], None
    for i, good in enumerate(ok):
        if good and start is None:
            start = i
        if start is not None and (not good or i == len(ok) - 1):
            end = i if good else i - 1
            runs.append((rpms[start], rpms[end]))
            start = None
    if not runs:
        return None
    lo, hi = (min(taught_rpms), max(taught_rpms)) if len(taught_rpms) else (math.inf, -math.inf)
    return max(runs, key=lambda r: (r[0] <= hi and r[1] >= lo, r[1] - r[0], -r[0]))


def _range_text(found: tuple[float, float] | None, taught: tuple[float, float], tested: tuple[float, float]) -> str:
    """``found`` (from :func:`success_range`) in words, its ends against the taught range."""
    if found is None:
        return "at no tested speed"
    low, high = found
    if low == high:  # one speed alone
        where = (f"{taught[0] - low:g} rpm below the taught range" if low < taught[0] else
                 f"{low - taught[1]:g} rpm past the taught range" if low > taught[1] else "inside the taught range")
        return f"only at {low:g} rpm ({where})"
    ends = []
    if low < taught[0]:
        ends.append(f"{taught[0] - low:g} rpm below the taught range")
    elif low > taught[0]:
        ends.append(f"starting {low - taught[0]:g} rpm above its slow end")
    if high > taught[1]:
        ends.append(f"{high - taught[1]:g} rpm past it")
    elif high < taught[1]:
        ends.append(f"ending {taught[1] - high:g} rpm short of its fast end")
    if low == tested[0] or high == tested[1]:
        edge = " and ".join(w for w, hit in (("slowest", low == tested[0]), ("fastest", high == tested[1])) if hit)
        ends.append(f"still at the {edge} speed tested")
    return f"{low:g}–{high:g} rpm" + (f" ({', '.join(ends)})" if ends else " (the taught range exactly)")


def reading_lines(curves: pd.DataFrame, threshold: float, taught_rpms: Sequence[float]) -> list[str]:
    """Per policy, where success stays >= ``threshold`` at taught and at untaught positions."""
    if curves.empty:
        return []
    taught = (min(taught_rpms), max(taught_rpms))
    tested = (float(curves["rpm"].min()), float(curves["rpm"].max()))
    lines = []
    for policy in dict.fromkeys(curves["policy"]):
        parts = []
        for positions in ("taught", "untaught"):
            rows = curves[(curves["policy"] == policy) & (curves["positions"] == positions)]
            if rows.empty:
                continue
            n = int(rows["trials"].sum())
            s = int(rows["successes"].sum())
            parts.append(f"at {positions} positions {_range_text(success_range(rows, threshold, taught_rpms), taught, tested)}, "
                         f"{100 * s / n:.0f} % of {n} trials overall")
        lines.append(f"**{policy}**: success ≥ {100 * threshold:.0f} % " + "; ".join(parts)
                     + f" (taught {taught[0]:g}–{taught[1]:g} rpm, tested {tested[0]:g}–{tested[1]:g} rpm).")
    return lines


def markdown(cells: pd.DataFrame, curves: pd.DataFrame, cfg: GeneralisationConfig, taught_rpms: Sequence[float]) -> str:
    """``tables/generalisation.md``: the reading and the curves' numbers."""
    if curves.empty:
        return f"No trials of task '{cfg.task}' (and no ceiling): nothing mapped.\n"
    out = [f"- {line}" for line in reading_lines(curves, cfg.threshold, taught_rpms)] + [""]
    rpms = sorted(curves["rpm"].unique())
    out.append("| policy | positions | " + " | ".join(f"{r:g}" for r in rpms) + " |")
    out.append("|---|---|" + "---|" * len(rpms))
    for (policy, positions), rows in curves.groupby(["policy", "positions"], sort=False):
        by = dict(zip(rows["rpm"], zip(rows["successes"], rows["trials"])))
        out.append(f"| {policy} | {positions} | " + " | ".join(
            f"{by[r][0]}/{by[r][1]}" if r in by else "–" for r in rpms) + " |")
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------- figures


def plot_maps(cells: pd.DataFrame, taught_rpms: Sequence[float], path: str | Path, dpi: int = 150) -> None:
    """Success rate per rpm (x) and start position (y), one panel per policy, the ceiling last; the
    taught conditions (a taught position at a taught speed) outlined in black."""
    from matplotlib.patches import Rectangle

    from movgrasp.analysis.figures import _save, plt

    policies = list(dict.fromkeys(cells["policy"]))
    rpms = sorted(cells["rpm"].unique())
    positions = sorted(cells["position_m"].unique())
    taught_pos = sorted(cells.loc[cells["positions"] == "taught", "position_m"].unique())
    n = max(1, len(policies))
    fig, axes = plt.subplots(1, n, figsize=(0.42 * len(rpms) * n + 1.8, 0.36 * len(positions) + 1.9), squeeze=False)
    image = None
    for ax, policy in zip(axes.flat, policies):
        grid = np.full((len(positions), len(rpms)), np.nan)
        rows = cells[cells["policy"] == policy]
        for rpm, y, rate in zip(rows["rpm"], rows["position_m"], rows["success_rate"]):
            grid[positions.index(y), rpms.index(rpm)] = rate
        image = ax.imshow(grid, vmin=0, vmax=1, cmap="RdYlGn", aspect="auto", origin="lower")
        for i in range(len(positions)):
            for j in range(len(rpms)):
                v = grid[i, j]
                ax.text(j, i, "–" if np.isnan(v) else f"{100 * v:.0f}", ha="center", va="center", fontsize=6.5,
                        color="white" if not np.isnan(v) and (v < 0.2 or v > 0.85) else "black")
        for y in taught_pos:
            for rpm in taught_rpms:
                if rpm in rpms:  # a taught condition on the grid: its cell outlined
                    ax.add_patch(Rectangle((rpms.index(rpm) - 0.5, positions.index(y) - 0.5), 1, 1,
                                           fill=False, edgecolor="black", linewidth=1.8))
                elif rpms[0] < rpm < rpms[-1]:  # between two tested speeds (75 rpm on a 10 rpm grid): a bar there
                    x = float(np.interp(rpm, rpms, np.arange(len(rpms))))
                    ax.plot([x, x], [positions.index(y) - 0.5, positions.index(y) + 0.5], color="black", linewidth=2.2)
        ax.set_xticks(range(len(rpms)), [f"{r:g}" for r in rpms], fontsize=7, rotation=90)
        ax.set_yticks(range(len(positions)),
                      [f"{1000 * y:.1f}{' *' if y in taught_pos else ''}" for y in positions], fontsize=7)
        ax.set_xlabel("belt speed [rpm]", fontsize=8)
        ax.set_title(policy, fontsize=9)
    axes.flat[0].set_ylabel("start position across the belt [mm]\n(* taught lane)", fontsize=8)
    fig.tight_layout()
    if image is not None:
        fig.colorbar(image, ax=axes.ravel().tolist(), fraction=0.02, pad=0.01).set_label("success rate", fontsize=8)
    fig.suptitle("Success rate [%] over belt speed and start position; outlined (or a bar between two speeds): "
                 f"taught lane at a taught speed ({', '.join(f'{r:g}' for r in taught_rpms)} rpm)", fontsize=9, y=1.03)
    _save(fig, path, dpi)


def plot_curves(curves: pd.DataFrame, taught_rpms: Sequence[float], threshold: float, confidence: float,
                path: str | Path, dpi: int = 150) -> None:
    """Success against rpm at taught and untaught positions, Wilson bands; one panel per policy."""
    from movgrasp.analysis.figures import _save, plt

    policies = list(dict.fromkeys(curves["policy"]))
    n = max(1, len(policies))
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n + 0.6, 3.1), squeeze=False, sharey=True)
    style = {"taught": dict(color="tab:blue", marker="o", linestyle="-", markersize=4),
             "untaught": dict(color="tab:orange", marker="s", linestyle="--", markersize=3)}
    for ax, policy in zip(axes.flat, policies):
        ax.axvspan(min(taught_rpms), max(taught_rpms), color="0.9", zorder=0, label="taught speeds")
        ax.axhline(threshold, color="0.5", linestyle=":", linewidth=0.8)
        for positions in ("taught", "untaught"):
            rows = curves[(curves["policy"] == policy) & (curves["positions"] == positions)].sort_values("rpm")
            if rows.empty:
                continue
            ax.fill_between(rows["rpm"], rows["ci_low"], rows["ci_high"], color=style[positions]["color"], alpha=0.18,
                            linewidth=0)
            ax.plot(rows["rpm"], rows["success_rate"], label=f"{positions} positions", **style[positions])
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel("belt speed [rpm]", fontsize=8)
        ax.set_title(policy, fontsize=9)
        ax.tick_params(labelsize=7)
    axes.flat[0].set_ylabel(f"success rate (Wilson {100 * confidence:.0f} % band)", fontsize=8)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.tight_layout()
    fig.legend(handles, labels, fontsize=7, loc="upper center", ncol=3, bbox_to_anchor=(0.5, 0.0))
    _save(fig, path, dpi)


__all__ = [
    "CEILING_LABEL", "GeneralisationConfig", "cell_table", "curve_table", "markdown", "plot_curves", "plot_maps",
    "reading_lines", "success_range", "task_trials",
]
