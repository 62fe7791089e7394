"""Which cheap screen predicts closed-loop success? Each run's training and validation figures beside its Table I.

A design study spends most of its time on closed-loop episodes. This study asks, over every
run already trained and evaluated, which of the figures that cost fewer or no episodes ranks
the runs as Table I does: the training metrics (best teacher-forced validation loss, the
free-running validation loss, the final training loss, the attention figures) and the
``validate`` stage's closed-loop score of the checkpoint it chose (on trial seeds that Table I
never uses). A *folder* is laid out as the pipeline writes it (``models/<run>/metrics.json``,
``results/<run>/trials.csv``, ``results/validation/<run>/metrics.json``): a repro's clone, or a
study's ``paths.models`` / ``paths.results`` parent::

    python studies/screens.py --folder baseline=<repro> --folder w4=<study>/w4 --trials 10 --out screens

writes ``<out>/screens.csv`` (one row per run: Table I successes of the first ``--trials``
trials per cell, and each screen), ``<out>/screens.md`` (the rows, and each screen's Spearman
rank correlation with the Table I successes over the runs that have it) and
``<out>/screens.png`` (each screen against the successes).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from movgrasp.analysis.trials import labelled_folders

#: Screens: (column, where it comes from, how it is read). Losses should correlate negatively.
SCREENS = (
    ("validation_rate", "validate stage: closed-loop success of the chosen checkpoint", "higher is better"),
    ("best_val_loss", "train: best teacher-forced validation loss", "lower is better"),
    ("val_free_loss", "train: free-running validation loss", "lower is better"),
    ("train_loss", "train: final training loss", "lower is better"),
    ("object_sensitivity_rad", "train: mean object sensitivity", "higher is better"),
    ("min_tracking_keypoints", "train: least keypoints tracking the object", "higher is better"),
    ("object_x_r2", "train: object read-out R²", "higher is better"),
)


def _json(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text()) if path.is_file() else {}


def collect(label: str, folder: Path, task: str, trials: int) -> list[dict[str, Any]]:
    """One row per run of ``folder`` with Table I trials and training metrics."""
    rows = []
    for csv in sorted((folder / "results").glob("*/trials.csv")):
        run = csv.parent.name
        metrics = _json(folder / "models" / run / "metrics.json")
        if not metrics:
            continue
        d = pd.read_csv(csv)
        d = d[d.task == task]
        if trials > 0:
            d = d[d.trial < trials]
        if d.empty:
            continue
        attention = metrics.get("attention", {})
        validation = _json(folder / "results" / "validation" / run / "metrics.json").get("overall", {})
        rows.append({
            "folder": label, "run": run, "trials": len(d), "successes": int(d.success.sum()),
            "no_reach": int((d.failure == "no_reach").sum()),
            "validation_rate": validation.get("rate"), "best_val_loss": metrics.get("best_val_loss"),
            "val_free_loss": metrics.get("val_free_loss"), "train_loss": metrics.get("train_loss"),
            "object_sensitivity_rad": attention.get("mean_object_sensitivity_rad"),
            "min_tracking_keypoints": attention.get("min_tracking_keypoints"),
            "object_x_r2": attention.get("object_x_r2"),
        })
    return rows


def correlations(df: pd.DataFrame) -> pd.DataFrame:
    """Per screen: runs that have it and its Spearman rank correlation with the Table I successes."""
    out = []
    for column, source, reading in SCREENS:
        pair = df[[column, "successes"]].dropna()
        rho = pair[column].rank().corr(pair.successes.rank()) if len(pair) >= 3 else float("nan")
        out.append({"screen": column, "source": source, "reading": reading, "runs": len(pair), "spearman": rho})
    return pd.DataFrame(out)


def markdown(df: pd.DataFrame, corr: pd.DataFrame) -> str:
    lines = ["| screen | from | runs | Spearman ρ with Table I successes |", "|---|---|---:|---:|"]
    for r in corr.itertuples():
        rho = "–" if np.isnan(r.spearman) else f"{r.spearman:+.2f}"
        lines.append(f"| `{r.screen}` | {r.source} ({r.reading}) | {r.runs} | {rho} |")
    lines += ["", "| folder | run | Table I | no reach | validation rate | best val loss | free val loss | train loss |",
              "|---|---|---:|---:|---:|---:|---:|---:|"]

    def num(value: Any, fmt: str) -> str:
        return "–" if value is None or (isinstance(value, float) and np.isnan(value)) else format(value, fmt)

    for r in df.itertuples():
        lines.append(f"| {r.folder} | {r.run} | {r.successes}/{r.trials} | {r.no_reach} | {num(r.validation_rate, '.2f')} | "
                     f"{num(r.best_val_loss, '.4f')} | {num(r.val_free_loss, '.4f')} | {num(r.train_loss, '.4f')} |")
    return "\n".join(lines) + "\n"


def draw(df: pd.DataFrame, corr: pd.DataFrame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [r for r in corr.itertuples() if r.runs >= 3]
    if not shown:
        return
    cols = min(4, len(shown))
    rows = -(-len(shown) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 2.7 * rows), squeeze=False)
    for ax in axes.flat[len(shown):]:
        ax.set_visible(False)
    folders = list(dict.fromkeys(df.folder))
    for ax, r in zip(axes.flat, shown):
        for i, folder in enumerate(folders):
            g = df[df.folder == folder]
            ax.scatter(g[r.screen], g.successes / g.trials, s=18, color=f"C{i}", label=folder)
        ax.set_xlabel(r.screen, fontsize=8)
        ax.set_title(f"ρ = {r.spearman:+.2f} (n = {r.runs})", fontsize=9)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("Table I success rate", fontsize=8)
    axes[0][0].legend(fontsize=6)
    fig.suptitle("Cheap screens against closed-loop success (Spearman rank correlation over runs)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--folder", action="append", default=[], metavar="LABEL=FOLDER", required=True,
                    help="a label and a folder with models/ and results/ (repeatable)")
    ap.add_argument("--task", default="table1")
    ap.add_argument("--trials", type=int, default=10, help="the first trials per cell (0: all), alike for every run")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    try:
        folders = labelled_folders(args.folder, ("models", "results"))
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    rows = [row for label, folder in folders for row in collect(label, folder, args.task, args.trials)]
    if not rows:
        raise SystemExit(f"no run in {', '.join(str(f) for _, f in folders)} has both {args.task} trials and training metrics")
    df = pd.DataFrame(rows)
    corr = correlations(df)
    args.out.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out / "screens.csv", index=False, float_format="%.6g")
    text = markdown(df, corr)
    (args.out / "screens.md").write_text(text)
    draw(df, corr, args.out / "screens.png")
    print(text)


if __name__ == "__main__":
    main()
