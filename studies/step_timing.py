"""Belt steps: success by how long before the object's arrival the belt changes speed.

A ``step-<a>-<b>`` trial changes the belt speed a seeded time before the object would reach the
robot at the first speed, uniform in ``world.step_before_arrival_s`` (0.5-1.5 s in the paper
config). ``trials.csv`` records the trial seed, not that time; this script draws it again from
the seed with the twin's own :meth:`movgrasp.world.BeltProfile.from_condition`, so a step cell's
trials can be split by where in the approach the step falls::

    python studies/step_timing.py --folder chunk5=<sweep>/0 --folder chunk5=<sweep>/1 \
        --runs 'proposed-tdnn-*' --params params.yaml --bins 4 --out step_timing

Per label, step condition and lead bin (``--bins`` equal bins over the range): the trials, the
successes with a Wilson 95 % interval and the failure labels. Writes ``<out>/step_timing.csv``,
``<out>/step_timing.md`` and ``<out>/step_timing.png`` (success against the lead, one panel per
step condition, one line per label).
"""

from __future__ import annotations

import argparse
import fnmatch
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd
import yaml

from movgrasp.analysis.stats import wilson_interval
from movgrasp.analysis.trials import labelled_folders
from movgrasp.vocabulary import CONDITIONS, FAILURE_LABELS


def step_lead_range(params: Path) -> tuple[float, float]:
    """``world.step_before_arrival_s`` of a params file, as the evaluation drew the step times from it."""
    try:
        values = yaml.safe_load(params.read_text())["world"]["step_before_arrival_s"]
        low, high = (float(v) for v in values)
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as err:
        raise ValueError(f"--params {params}: no world.step_before_arrival_s [low, high] ({err})") from err
    if not 0.0 <= low < high:
        raise ValueError(f"--params {params}: world.step_before_arrival_s must be [low, high] with 0 <= low < high")
    return low, high


def step_trials(folders: Sequence[tuple[str, Path]], runs: str, lead_range: tuple[float, float],
                trials: int = 0, task: str = "table1") -> pd.DataFrame:
    """Every step-condition trial of ``task`` in the folders' runs, with ``lead_s``: the step's time before arrival."""
    from movgrasp.world import BeltProfile

    parts = []
    for label, folder in folders:
        for path in sorted((folder / "results").glob("*/trials.csv")):
            if path.parent.name == "validation" or not fnmatch.fnmatch(path.parent.name, runs):
                continue
            d = pd.read_csv(path, keep_default_na=False)
            d = d[(d.task == task) & d.condition.str.startswith("step-")]
            if trials > 0:
                d = d[d.trial < trials]
            parts.append(d.assign(label=label, run=path.parent.name))
    if not parts or all(p.empty for p in parts):
        raise ValueError(f"no step-condition {task} trials in runs matching {runs!r} of the given folders")
    d = pd.concat(parts, ignore_index=True)
    # The lead is drawn from the trial seed alone; the speeds' bounds do not enter it, so none are checked here.
    d["lead_s"] = [BeltProfile.from_condition(c, int(s), step_before_arrival_s=lead_range, rpm_limits=(0.0, 1e9))
                   .step_before_arrival_s for c, s in zip(d.condition, d.trial_seed)]
    return d


def by_lead(d: pd.DataFrame, lead_range: tuple[float, float], bins: int) -> pd.DataFrame:
    """Trials, successes, Wilson interval and failures per (label, condition, lead bin)."""
    edges = np.linspace(*lead_range, bins + 1)
    index = np.clip(np.searchsorted(edges, d.lead_s.to_numpy(), side="right") - 1, 0, bins - 1)
    d = d.assign(bin=index)
    rows = []
    for (label, condition, b), g in d.groupby(["label", "condition", "bin"], sort=False):
        ok, n = int(g.success.astype(bool).sum()), len(g)
        low, high = wilson_interval(ok, n)
        row = {"label": label, "condition": condition, "lead_from_s": round(float(edges[b]), 4),
               "lead_to_s": round(float(edges[b + 1]), 4), "trials": n, "successes": ok,
               "rate": ok / n, "rate_low": low, "rate_high": high}
        row.update({f: int((g.failure == f).sum()) for f in FAILURE_LABELS})
        rows.append(row)
    order = {label: i for i, label in enumerate(dict.fromkeys(d.label))}
    out = pd.DataFrame(rows)
    return out.sort_values(["label", "condition", "lead_from_s"], key=lambda c: c.map(order) if c.name == "label" else c,
                           kind="stable").reset_index(drop=True)


def markdown(table: pd.DataFrame) -> str:
    failures = [f for f in FAILURE_LABELS if table[f].sum() > 0]
    lines = ["| label | condition | step before arrival [s] | successes | % [95 %] | " + " | ".join(failures) + " |",
             "|---|---|---|---:|---|" + "---:|" * len(failures)]
    for r in table.itertuples():
        lines.append(f"| {r.label} | {r.condition} | {r.lead_from_s:g}–{r.lead_to_s:g} | {r.successes}/{r.trials} | "
                     f"{100 * r.rate:.0f} [{100 * r.rate_low:.0f}–{100 * r.rate_high:.0f}] | "
                     + " | ".join(str(getattr(r, f)) for f in failures) + " |")
    return "\n".join(lines) + "\n"


def draw(table: pd.DataFrame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seen = list(dict.fromkeys(table.condition))
    conditions = [c for c in CONDITIONS if c in seen] + [c for c in seen if c not in CONDITIONS]  # Table I's order first
    fig, axes = plt.subplots(1, len(conditions), figsize=(4.6 * len(conditions), 3.6), sharey=True, squeeze=False)
    for ax, condition in zip(axes[0], conditions):
        for label, g in table[table.condition == condition].groupby("label", sort=False):
            mid = (g.lead_from_s + g.lead_to_s) / 2
            ax.errorbar(mid, 100 * g.rate, yerr=[100 * (g.rate - g.rate_low), 100 * (g.rate_high - g.rate)],
                        marker="o", capsize=3, label=f"{label} ({g.successes.sum()}/{g.trials.sum()})")
        ax.set_title(condition)
        ax.set_xlabel("belt step before the object's arrival [s]")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[0][0].set_ylabel("success [%] (Wilson 95 %)")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--folder", action="append", default=[], metavar="LABEL=FOLDER",
                    help="a folder laid out as the pipeline writes it (results/<run>/trials.csv); a label may repeat")
    ap.add_argument("--runs", default="*", help="only runs whose name matches this glob (e.g. 'proposed-tdnn-*')")
    ap.add_argument("--params", type=Path, default=Path("params.yaml"), help="the params the trials ran with (world.step_before_arrival_s)")
    ap.add_argument("--bins", type=int, default=4, help="equal lead bins over world.step_before_arrival_s")
    ap.add_argument("--trials", type=int, default=0, help="the first trials per cell (0: all)")
    ap.add_argument("--task", default="table1")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    try:
        if not args.folder:
            raise ValueError("--folder: give at least one LABEL=FOLDER")
        if args.bins < 1:
            raise ValueError(f"--bins {args.bins}: must be at least 1")
        lead_range = step_lead_range(args.params)
        table = by_lead(step_trials(labelled_folders(args.folder), args.runs, lead_range, args.trials, args.task),
                        lead_range, args.bins)
    except ValueError as err:
        raise SystemExit(f"step_timing: {err}") from None
    args.out.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out / "step_timing.csv", index=False)
    (args.out / "step_timing.md").write_text(markdown(table))
    draw(table, args.out / "step_timing.png")
    print(f"step_timing: {int(table.trials.sum())} step trials in {len(table)} rows -> {args.out}")


if __name__ == "__main__":
    main()
