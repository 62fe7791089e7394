"""Any checkpoints as one seed ensemble, cell for cell beside each member's own trials.

The pipeline's ``ensemble`` stage steps the validated seeds of each Table I row together
(:mod:`movgrasp.seed_ensemble`); this study does the same for any checkpoints of one method and
model kind (other seeds, other studies' runs, more or fewer members), on the trials of a params
file's ``eval`` and ``world`` (the same trial seeds), so each cell sits beside every member's own
``trials.csv`` trial for trial::

    python studies/ensemble.py --checkpoint models/proposed-tdnn-s0/validated.ckpt \\
        --checkpoint models/proposed-tdnn-s1/validated.ckpt --checkpoint models/proposed-tdnn-s2/validated.ckpt \\
        --member s0=results/proposed-tdnn-s0/trials.csv --member s1=... --member s2=... \\
        --params params.yaml --tasks table1 --trials 10 --out ensemble

Writes ``<out>/results/<method>-<model>-ensemble/`` as the evaluate stage writes a run
(``trials.csv`` with ``seed`` -1 for the ensemble, ``metrics.json``, videos) and
``<out>/ensemble.{csv,md,png}``: per Table I (condition, taught / untaught) cell, the ensemble's
successes beside each ``--member``'s on the same trial seeds.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd
import yaml

from movgrasp.seed_ensemble import EnsemblePolicy, evaluate_ensemble as run_ensemble
from movgrasp.vocabulary import CONDITIONS, FAILURE_LABELS

KEYS = ["task", "condition", "lane", "trial", "trial_seed"]  # one trial, in every run's trials.csv


def evaluate_ensemble(checkpoints: Sequence[Path], params: dict[str, Any], out: Path, tasks: Sequence[str] = (),
                      trials: int = 0, workers: int | None = None, progress_for: Any = None,
                      members: Sequence[tuple[str, pd.DataFrame]] = ()) -> Any:
    """Run the evaluation's trials (``params``' eval and world) with the ensemble; returns the EvalResult.

    ``progress_for(total)``, given the number of trials, returns the evaluation's ``progress`` callback.
    Each of ``members`` (label, its trials.csv) must hold every Table I trial the ensemble will run,
    checked before any trial runs.
    """
    from movgrasp.rollout.eval_config import eval_config_from_mapping
    from movgrasp.rollout.grid import build_trials, for_model
    from movgrasp.world import WorldConfig

    for path in checkpoints:
        if not Path(path).is_file():
            raise ValueError(f"--checkpoint {path}: no such file")
    policy = EnsemblePolicy(checkpoints)
    raw = dict(params.get("eval") or {})
    raw.pop("checkpoint", None)
    if tasks:
        unknown = [t for t in tasks if t not in (raw.get("tasks") or {})]
        if unknown:
            raise ValueError(f"--tasks: {', '.join(unknown)} not among eval.tasks ({', '.join(raw.get('tasks') or {})})")
        raw["run_tasks"] = list(tasks)
    if trials:
        raw["tasks"] = {name: {**task, "trials": trials} for name, task in raw["tasks"].items()}
    if workers is not None:
        raw["workers"] = workers
    world = WorldConfig.from_dict(params.get("world") or {})
    cfg = eval_config_from_mapping(raw, world=world)
    cfg = dataclasses.replace(cfg, grid=for_model(cfg.grid, policy.name, list(params.get("models") or {}) or None))
    folder = out / "results" / f"{policy.method}-{policy.name}-ensemble"
    grid = build_trials(cfg.grid)
    table1 = pd.DataFrame([(t.task, t.condition, t.lane, t.trial, t.trial_seed) for t in grid if t.task == "table1"],
                          columns=KEYS)
    for label, d in members:
        _covers(label, table1, d)
    progress = progress_for(len(grid)) if progress_for else None
    return run_ensemble(checkpoints, folder, cfg, world, progress=progress)


def _covers(label: str, trials: pd.DataFrame, member: pd.DataFrame) -> pd.DataFrame:
    """``member``'s rows for ``trials`` (columns :data:`KEYS`), in their order; ValueError naming a missing one."""
    joined = trials[KEYS].merge(member[member.task.isin(trials.task.unique())][KEYS + ["success"]], on=KEYS, how="left")
    if joined.success.isna().any():
        missing = joined[joined.success.isna()].iloc[0]
        raise ValueError(f"--member {label}: no trial {missing.condition} lane {missing.lane} trial {missing.trial} "
                         f"(trial seed {missing.trial_seed}) of the ensemble's")
    return joined


def compare(ensemble: pd.DataFrame, members: Sequence[tuple[str, pd.DataFrame]], task: str = "table1") -> pd.DataFrame:
    """Successes per (condition, positions) cell: the ensemble's, and each member's on the same trial seeds."""
    base = ensemble[ensemble.task == task][KEYS + ["positions", "success", "failure"]].reset_index(drop=True)
    if base.empty:
        raise ValueError(f"the ensemble ran no {task} trials")
    table = base.groupby(["condition", "positions"]).agg(trials=("success", "size"), ensemble=("success", "sum"))
    for label, d in members:
        joined = _covers(label, base, d)
        table[label] = joined.assign(positions=base.positions.values) \
            .groupby(["condition", "positions"]).success.sum().astype(int)
    order = {c: i for i, c in enumerate(CONDITIONS)}
    table = table.reset_index()
    table = table.sort_values(["condition", "positions"], key=lambda c: c.map(order) if c.name == "condition" else c,
                              kind="stable").reset_index(drop=True)
    return table


def markdown(table: pd.DataFrame, labels: Sequence[str], failures: dict[str, int]) -> str:
    head = "| condition | positions | trials | ensemble | " + " | ".join(labels) + " |"
    lines = [head, "|---|---|---:|---:|" + "---:|" * len(labels)]
    for r in table.to_dict("records"):  # labels need not be identifiers
        lines.append(f"| {r['condition']} | {r['positions']} | {r['trials']} | {r['ensemble']} | "
                     + " | ".join(str(r[label]) for label in labels) + " |")
    total = {label: int(table[label].sum()) for label in ["ensemble", *labels]}
    lines.append(f"| all | | {int(table.trials.sum())} | " + " | ".join(str(total[k]) for k in total) + " |")
    shown = ", ".join(f"{k} {v}" for k, v in failures.items() if v)
    return "\n".join(lines) + f"\n\nThe ensemble's failures: {shown or 'none'}.\n"


def draw(table: pd.DataFrame, labels: Sequence[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = [f"{c}\n{p}" for c, p in zip(table.condition, table.positions)]
    x = np.arange(len(cells))
    series = [*labels, "ensemble"]
    width = 0.8 / len(series)
    fig, ax = plt.subplots(figsize=(max(8.0, 0.75 * len(cells)), 4.4))
    greys = plt.cm.Greys(np.linspace(0.35, 0.7, max(len(labels), 1)))
    for k, label in enumerate(series):
        rate = 100 * table[label] / table.trials
        colour = "tab:red" if label == "ensemble" else greys[k]
        ax.bar(x + (k - (len(series) - 1) / 2) * width, rate, width,
               label=f"{label} ({int(table[label].sum())}/{int(table.trials.sum())})", color=colour)
    ax.set_xticks(x, cells, fontsize=7)
    ax.set_ylabel("success [%]")
    ax.set_ylim(0, 105)
    ax.axhline(95, color="tab:red", lw=0.8, ls="--", alpha=0.6)  # the closed-loop goal per cell
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=len(series), frameon=False)
    ax.set_title("Table I cells: the ensemble beside its members, on the same trial seeds")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> None:
    from tqdm import tqdm

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", action="append", type=Path, default=[], help="a member's checkpoint (repeat)")
    ap.add_argument("--member", action="append", default=[], metavar="LABEL=TRIALS_CSV",
                    help="a member's own trials.csv to set beside the ensemble's (repeat)")
    ap.add_argument("--params", type=Path, default=Path("params.yaml"), help="the composed params (eval, world, models)")
    ap.add_argument("--tasks", nargs="*", default=["table1"], help="eval.tasks to run (default: table1)")
    ap.add_argument("--trials", type=int, default=0, help="trials per cell (0: the params' own)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: the params' eval.workers)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    bars: list[Any] = []

    def progress_for(total: int) -> Any:
        def progress(n: int) -> None:  # the bar appears once the inputs are checked
            if not bars:
                bars.append(tqdm(total=total, desc="ensemble", unit="trial", file=sys.stderr, dynamic_ncols=True))
            bars[0].update(n)
        return progress

    try:
        if args.trials < 0:
            raise ValueError(f"--trials {args.trials}: must be 0 or more")
        try:
            params = yaml.safe_load(args.params.read_text())
        except (OSError, yaml.YAMLError) as err:
            raise ValueError(f"--params {args.params}: {err}") from None
        if not isinstance(params, dict) or not isinstance(params.get("eval"), dict):
            raise ValueError(f"--params {args.params}: no eval mapping")
        members = []
        for item in args.member:
            label, sep, csv = item.partition("=")
            if not sep or not label or not Path(csv).is_file():
                raise ValueError(f"--member {item!r}: expected LABEL=TRIALS_CSV of an existing file")
            if label in ["ensemble", *(m for m, _ in members)]:
                raise ValueError(f"--member {item!r}: the label {label!r} is taken (labels name the table's columns)")
            members.append((label, pd.read_csv(csv, keep_default_na=False)))
        if "table1" not in args.tasks:
            raise ValueError(f"--tasks {' '.join(args.tasks)}: the comparison is of Table I cells; include table1")
        result = evaluate_ensemble(args.checkpoint, params, args.out, args.tasks, args.trials, args.workers, progress_for,
                                   members)
        ensemble = pd.read_csv(result.out_dir / "trials.csv", keep_default_na=False)
        table = compare(ensemble, members)
    except ValueError as err:
        raise SystemExit(f"ensemble: {err}") from None
    finally:
        for bar in bars:
            bar.close()
    labels = [label for label, _ in members]
    failed = ensemble[(ensemble.task == "table1") & (ensemble.success == 0)]
    failures = {f: int((failed.failure == f).sum()) for f in FAILURE_LABELS}
    table.to_csv(args.out / "ensemble.csv", index=False)
    (args.out / "ensemble.md").write_text(markdown(table, labels, failures))
    draw(table, labels, args.out / "ensemble.png")
    print(f"ensemble: {int(table.ensemble.sum())}/{int(table.trials.sum())} Table I trials -> {args.out}")


if __name__ == "__main__":
    main()
