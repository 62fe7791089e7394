"""Design configurations over training seeds: each run's Table I, training conditions and failures, side by side.

A design study trains one configuration over several seeds and judges each run in closed loop;
the runs may lie in a repro's clone, in a study's folders or in ``movgrasp.ablate`` job folders.
A *folder* is laid out as the pipeline writes it (``models/<run>/metrics.json``,
``results/<run>/trials.csv``, ``results/validation/<run>/checkpoints.csv``); every run in it with
Table I trials counts, under the folder's label (a label may name several folders)::

    python studies/seeds.py --folder baseline=<repro> --folder noise-0.1=<sweep>/0 --folder noise-0.1=<sweep>/2 \
        --runs 'proposed-lstm-*' --trials 10 --out seeds

Per run, over the first ``--trials`` trials of each Table I cell: the successes, in all and per belt
condition (columns named after the conditions, with ``condition_trials`` trials each); those at the
*training conditions* (taught lanes at the belt speeds the augmented data hold: fixed 50, 75 and
100 rpm), which no design is done without (the open-loop replay of the data grasps 27/27 there);
taught / untaught and fixed / step / random; the worst (condition, taught/untaught) cell; the
failure labels; and the validation successes of the checkpoint the ``validate`` stage chose.
Writes ``<out>/seeds.csv`` (one row per run), ``<out>/seeds.md`` (the runs and, per label, the
mean ± sd over seeds) and ``<out>/seeds.png`` (each seed's successes per label, in all, at the training conditions and per belt
condition).

``--recorded LABEL=CSV`` adds the rows labelled LABEL of an earlier ``seeds.csv`` (or of
``reports/ablations_runs.csv``, which gathers them), so new runs stand beside recorded ones
whose folders are gone; recorded rows come first, in the order given.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Sequence

import pandas as pd

from movgrasp.analysis.trials import labelled_folders
from movgrasp.vocabulary import CONDITIONS, FAILURE_LABELS

#: Belt conditions whose speeds the augmented training data hold (speed ratios 1, 1.5, 2 of 50 rpm).
TRAINING_CONDITIONS = ("fixed-50", "fixed-75", "fixed-100")


def run_row(label: str, folder: Path, run: str, trials: int) -> dict[str, Any] | None:
    """One run's figures, or None when it has no Table I trials."""
    d = pd.read_csv(folder / "results" / run / "trials.csv")
    d = d[d.task == "table1"]
    if trials > 0:
        d = d[d.trial < trials]
    if d.empty:
        return None
    metrics_path = folder / "models" / run / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.is_file() else {}
    row: dict[str, Any] = {"label": label, "folder": str(folder), "run": run, "seed": metrics.get("seed"),
                           "trials": len(d), "successes": int(d.success.sum())}
    taught = d.positions == "taught"
    training = d[taught & d.condition.isin(TRAINING_CONDITIONS)]
    row.update(training_trials=len(training), training_successes=int(training.success.sum()),
               taught=int(d[taught].success.sum()), untaught=int(d[~taught].success.sum()),
               fixed=int(d[d.condition.str.startswith("fixed")].success.sum()),
               step=int(d[d.condition.str.startswith("step")].success.sum()),
               random=int(d[d.condition == "random"].success.sum()))
    per_condition = d.groupby("condition").success.agg(["sum", "count"])
    row.update({c: int(per_condition.loc[c, "sum"]) for c in CONDITIONS if c in per_condition.index and c not in row})
    counts = set(per_condition["count"])
    row["condition_trials"] = counts.pop() if len(counts) == 1 else None  # trials per condition, when alike
    cells = d.groupby(["condition", "positions"]).success.agg(["sum", "count"])
    worst = (cells["sum"] / cells["count"]).idxmin()
    row.update(worst_cell=f"{worst[0]}, {worst[1]}", worst_successes=int(cells.loc[worst, "sum"]),
               worst_trials=int(cells.loc[worst, "count"]))
    row.update({label_: int((d.failure == label_).sum()) for label_ in FAILURE_LABELS})
    choice = folder / "results" / "validation" / run / "checkpoints.csv"
    if choice.is_file():
        chosen = pd.read_csv(choice).query("chosen")
        if len(chosen):
            row.update(validated=str(chosen.checkpoint.iloc[0]), validation_successes=int(chosen.successes.iloc[0]),
                       validation_trials=int(chosen.trials.iloc[0]))
    row["best_val_loss"] = metrics.get("best_val_loss")
    return row


def collect(folders: Sequence[tuple[str, Path]], trials: int, runs: str = "*") -> pd.DataFrame:
    """Every run whose name matches ``runs`` (a glob) in each folder, in order."""
    rows = [row for label, folder in folders for csv in sorted((folder / "results").glob(f"{runs}/trials.csv"))
            if (row := run_row(label, folder, csv.parent.name, trials)) is not None]
    return pd.DataFrame(rows)


def recorded(items: Sequence[str]) -> pd.DataFrame:
    """The rows of each ``LABEL=CSV`` argument's file whose label is LABEL; SystemExit naming it otherwise."""
    frames = []
    for item in items:
        label, sep, path = item.partition("=")
        if not sep or not label or not path:
            raise SystemExit(f"--recorded {item!r}: expected LABEL=CSV")
        try:
            rows = pd.read_csv(path)
        except (OSError, pd.errors.ParserError, UnicodeDecodeError) as exc:
            raise SystemExit(f"--recorded {item!r}: cannot read {path}: {exc}") from None
        if "label" not in rows or not (rows.label == label).any():
            raise SystemExit(f"--recorded {item!r}: {path} has no row labelled {label!r}")
        frames.append(rows[rows.label == label])
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def summary(df: pd.DataFrame) -> pd.DataFrame:
    """Per label: runs, the mean ± sd, min and max of the successes, and the pooled counts."""
    g = df.groupby("label", sort=False)
    out = pd.DataFrame({"runs": g.size(), "trials_per_run": g.trials.first(), "mean": g.successes.mean(),
                        "sd": g.successes.std(), "min": g.successes.min(), "max": g.successes.max(),
                        "training_mean": g.training_successes.mean(), "training_trials": g.training_trials.first()})
    return out.join(g[["successes", "training_successes", *FAILURE_LABELS]].sum())


def markdown(df: pd.DataFrame, summ: pd.DataFrame) -> str:
    lines = ["| configuration | runs | Table I successes per run, mean ± sd [min–max] | at the training conditions, mean per run | "
             + " | ".join(FAILURE_LABELS) + " |", "|---|---:|---|---|" + "---:|" * len(FAILURE_LABELS)]
    for label, r in summ.iterrows():
        sd = "–" if pd.isna(r["sd"]) else f"{r['sd']:.0f}"
        lines.append(f"| {label} | {int(r.runs)} | {r['mean']:.0f} ± {sd} [{int(r['min'])}–{int(r['max'])}] of {int(r.trials_per_run)} | "
                     f"{r.training_mean:.0f} of {int(r.training_trials)} | " + " | ".join(str(int(r[f])) for f in FAILURE_LABELS) + " |")
    lines += ["", "| configuration | run | Table I | training conditions | taught / untaught | fixed / step / random | "
              "worst cell | validation (chosen) |", "|---|---|---:|---:|---|---|---|---|"]
    for r in df.itertuples():
        validation = (f"{int(r.validation_successes)}/{int(r.validation_trials)} ({r.validated})"
                      if "validated" in df and isinstance(r.validated, str) else "–")
        lines.append(f"| {r.label} | {r.run} | {r.successes}/{r.trials} | {r.training_successes}/{r.training_trials} | "
                     f"{r.taught} / {r.untaught} | {r.fixed} / {r.step} / {r.random} | "
                     f"{r.worst_successes}/{r.worst_trials} ({r.worst_cell}) | {validation} |")
    return "\n".join(lines) + "\n"


def draw(df: pd.DataFrame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(dict.fromkeys(df.label))
    conditions = [c for c in CONDITIONS if c in df and df[c].notna().any()]
    panels = 3 if conditions else 2
    fig, axes = plt.subplots(1, panels, figsize=(max(6.0, 1.3 * len(labels) + 3.0) + (5.0 if conditions else 0.0), 4.2),
                             sharey=True, gridspec_kw={"width_ratios": [1, 1, 2.0][:panels]}, layout="constrained")
    for ax, (column, total, title) in zip(axes, (("successes", "trials", "Table I"),
                                                 ("training_successes", "training_trials", "training conditions"))):
        for i, label in enumerate(labels):
            g = df[df.label == label]
            rate = 100.0 * g[column] / g[total]
            ax.scatter([i] * len(g), rate, s=22, color=f"C{i}", zorder=3)
            ax.hlines(rate.mean(), i - 0.3, i + 0.3, color=f"C{i}", lw=2)
        ax.set_xticks(range(len(labels)), labels, rotation=25, ha="right", fontsize=8)
        ax.set_title(f"{title} (dot: seed, bar: mean)", fontsize=9)
    if conditions:  # per belt condition: a line per label through the seeds' mean, a dot per seed
        ax = axes[2]
        width = 0.8 / max(len(labels), 1)
        for i, label in enumerate(labels):
            g = df[(df.label == label) & df.condition_trials.notna()] if "condition_trials" in df else df.iloc[:0]
            if g.empty:
                continue
            rates = 100.0 * g[conditions].div(g.condition_trials, axis=0)
            x = [k + (i - (len(labels) - 1) / 2) * width for k in range(len(conditions))]
            for k, c in enumerate(conditions):
                ax.scatter([x[k]] * len(rates), rates[c], s=10, color=f"C{i}", zorder=3)
            ax.plot(x, rates.mean().values, color=f"C{i}", lw=1.2, label=label)
        ax.set_xticks(range(len(conditions)), conditions, rotation=25, ha="right", fontsize=8)
        ax.set_title("per belt condition (dot: seed, line: mean)", fontsize=9)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.25), frameon=False)  # below: the dots stay visible
    for ax in axes:
        ax.set_ylim(0, 100)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("success rate [%]")
    fig.savefig(path, dpi=110, bbox_inches="tight")  # the long labels and the legend stay in the picture
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--folder", action="append", default=[], metavar="LABEL=FOLDER",
                    help="a label and a folder with models/ and results/ (repeatable; a label may repeat)")
    ap.add_argument("--recorded", action="append", default=[], metavar="LABEL=CSV",
                    help="the rows labelled LABEL of an earlier seeds.csv or reports/ablations_runs.csv (repeatable)")
    ap.add_argument("--trials", type=int, default=10, help="the first trials per cell (0: all), alike for every run")
    ap.add_argument("--runs", default="*", help="only runs whose name matches this glob (e.g. 'proposed-lstm-*')")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    if not args.folder and not args.recorded:
        ap.error("give at least one --folder or --recorded")
    try:
        folders = labelled_folders(args.folder, ("results",))
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    new = collect(folders, args.trials, args.runs)
    if folders and new.empty:
        raise SystemExit(f"no run in {', '.join(str(f) for _, f in folders)} has Table I trials")
    old = recorded(args.recorded)
    if len(old) and len(new):
        if set(old.trials) != set(new.trials):
            raise SystemExit(f"--recorded rows count {sorted(set(old.trials))} Table I trials per run, the folders' runs "
                             f"{sorted(set(new.trials))}: compare runs over the same trials (--trials)")
        old = old[[c for c in new.columns if c in old.columns]]
    df = pd.concat([old, new], ignore_index=True) if len(old) else new
    summ = summary(df)
    args.out.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out / "seeds.csv", index=False, float_format="%.6g")
    text = markdown(df, summ)
    (args.out / "seeds.md").write_text(text)
    draw(df, args.out / "seeds.png")
    print(text)


if __name__ == "__main__":
    main()
