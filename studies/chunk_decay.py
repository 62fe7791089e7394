"""A chunked run's temporal-ensemble weights at run time, scored on the validation trials beside Table I's.

``models.<m>.chunk_decay`` weighs the K predictions made for a step by exp(-decay * i), i = 0 for
the oldest (:mod:`movgrasp.models.runtime`). It acts at run time only, so one trained checkpoint can
be judged at several values without training again. This study copies each ``--checkpoint`` with
each ``--decays`` value in its model config and evaluates every copy as the pipeline would: on the
validation trials (the params' ``validation.seed_base``, ``validation.trials`` per cell, as the
validate stage scores candidates) and on Table I's (``eval.tasks.table1``, ``--trials`` per cell),
through the evaluate stage's own function::

    python studies/chunk_decay.py --checkpoint models/proposed-tdnn-s2/validated.ckpt \\
        --checkpoint models/proposed-tdnn-s1/validated.ckpt --decays 0,-0.25,-0.5 \\
        --params params.yaml --trials 10 --out decay

Writes ``<out>/models/decay<d>/<run>/validated.ckpt`` (the copies), ``<out>/results/decay<d>/
{validation,table1}/<run>/`` (as the evaluate stage writes a run; a rerun resumes them) and
``<out>/chunk_decay.{csv,md}``: per run and decay, the validation and Table I successes, each
condition's, the worst (condition, taught / untaught) cell and the failures, and the decay that
validation would choose (the most validation successes; a tie goes to the value listed first, so
list the trained value first).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any, Sequence

import pandas as pd
import yaml

from movgrasp.vocabulary import CONDITIONS, FAILURE_LABELS, run_name

PARTS = ("validation", "table1")


def _decays(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--decays {text!r}: expected comma-separated numbers such as 0,-0.25,-0.5") from None
    if not all(math.isfinite(v) for v in values) or len(set(values)) != len(values):
        raise ValueError(f"--decays {text!r}: expected distinct finite numbers")
    return values


def copy_with_decay(src: Path, models: Path, decay: float) -> tuple[str, Path]:
    """Copy checkpoint ``src`` to ``models/<run>/validated.ckpt`` with ``chunk_decay`` = ``decay``; (run, path).

    Only the model config's ``chunk_decay`` changes (:func:`movgrasp.models.checkpoint.save_with_chunk_decay`).
    A checkpoint without action chunks (``chunk`` 1) is refused, naming the file.
    """
    from movgrasp.models.checkpoint import load_checkpoint, save_with_chunk_decay

    checkpoint = load_checkpoint(src)  # every entry checked before anything is written
    if checkpoint.model_config.chunk < 2:
        raise ValueError(f"--checkpoint {src}: chunk is {checkpoint.model_config.chunk}; chunk_decay acts with chunk > 1 only")
    run = run_name(checkpoint.method, checkpoint.name, checkpoint.seed)
    dst = models / run / "validated.ckpt"
    save_with_chunk_decay(src, dst, decay)
    return run, dst


def part_config(params: dict[str, Any], part: str, checkpoint: Any, models: Path, results: Path, trials: int,
                workers: int | None) -> dict[str, Any]:
    """The config the evaluate stage runs for one ``part`` (validation or table1) of one copy."""
    eval_conf = dict(params.get("eval") or {})
    tasks = dict(eval_conf.get("tasks") or {})
    if "table1" not in tasks:
        raise ValueError("--params: eval.tasks has no table1")
    table1 = dict(tasks["table1"])
    if part == "validation":
        validation = params.get("validation") or {}
        for key in ("seed_base", "trials"):
            if not isinstance(validation.get(key), int):
                raise ValueError(f"--params: validation.{key} missing (an integer)")
        eval_conf["seed_base"], table1["trials"] = validation["seed_base"], validation["trials"]
    elif trials:
        table1["trials"] = trials
    eval_conf.update(checkpoint="validated", run_tasks=["table1"], record_images=False, tasks={**tasks, "table1": table1})
    if workers is not None:
        eval_conf["workers"] = workers
    return {**params, "method": checkpoint.method, "model": checkpoint.name, "seed": checkpoint.seed, "eval": eval_conf,
            "paths": {**(params.get("paths") or {}), "models": str(models), "results": str(results)}}


def summarize(trials: pd.DataFrame) -> dict[str, Any]:
    """Successes of one part's ``trials.csv``: overall, per condition, the worst cell, the failures."""
    row: dict[str, Any] = {"successes": int(trials.success.sum()), "trials": len(trials)}
    for condition in (c for c in CONDITIONS if c in set(trials.condition)):
        row[condition] = int(trials.success[trials.condition == condition].sum())
    cells = trials.groupby(["condition", "positions"], sort=False).success.agg(["sum", "count"])
    rate = cells["sum"] / cells["count"]
    worst = rate.idxmin()
    row["worst_cell"], row["worst"] = f"{worst[0]}, {worst[1]}", f"{int(cells.loc[worst, 'sum'])}/{int(cells.loc[worst, 'count'])}"
    failures = trials.failure.fillna("").astype(str)
    for label in FAILURE_LABELS:
        row[label] = int((failures == label).sum())
    return row


def choose(table: pd.DataFrame, decays: Sequence[float]) -> dict[str, float]:
    """Per run, the decay with the most validation successes; a tie goes to the one listed first in ``decays``."""
    chosen = {}
    for run, rows in table.groupby("run", sort=False):
        scores = rows.set_index("decay")["validation"]
        present = [d for d in decays if d in scores.index]
        chosen[str(run)] = max(present, key=lambda d: (int(scores[d]), -present.index(d)))
    return chosen


def markdown(table: pd.DataFrame, chosen: dict[str, float]) -> str:
    """The study's table: one row per (run, decay), the chosen decay marked, then the chosen decays' total."""
    conditions = [c for c in CONDITIONS if c in table.columns]
    lines = ["| run | decay | validation | Table I | " + " | ".join(f"`{c}`" for c in conditions)
             + " | worst cell | dropped | knocked |",
             "|---|---:|---:|---:|" + "---:|" * len(conditions) + "---|---:|---:|"]
    for r in table.to_dict("records"):
        mark = " (chosen)" if chosen[r["run"]] == r["decay"] else ""
        lines.append(f"| {r['run']} | {r['decay']:g}{mark} | {r['validation']}/{r['validation_trials']} | "
                     f"{r['successes']}/{r['trials']} | " + " | ".join(str(r[c]) for c in conditions)
                     + f" | {r['worst_cell']} {r['worst']} | {r['dropped']} | {r['knocked']} |")
    first = table.groupby("run", sort=False).head(1).set_index("run")
    pick = table[[chosen[r] == d for r, d in zip(table.run, table.decay)]].set_index("run")
    lines += ["", f"Chosen by validation: Table I {int(pick.successes.sum())} of {int(pick.trials.sum())} against "
              f"{int(first.successes.sum())} at each run's first-listed decay."]
    return "\n".join(lines) + "\n"


def run_study(checkpoints: Sequence[Path], decays: Sequence[float], params: dict[str, Any], out: Path, trials: int,
              workers: int | None) -> pd.DataFrame:
    from omegaconf import OmegaConf

    from movgrasp.evaluate import evaluate_from_config
    from movgrasp.models.checkpoint import load_checkpoint

    for path in checkpoints:
        if not Path(path).is_file():
            raise ValueError(f"--checkpoint {path}: no such file")
    loaded = [load_checkpoint(p) for p in checkpoints]
    runs = [run_name(c.method, c.name, c.seed) for c in loaded]
    if len(set(runs)) != len(runs):
        raise ValueError(f"--checkpoint: two checkpoints of one run ({', '.join(sorted({r for r in runs if runs.count(r) > 1}))})")
    for c in loaded:
        if c.model_config.chunk < 2:
            raise ValueError(f"--checkpoint {c.path}: chunk is {c.model_config.chunk}; chunk_decay acts with chunk > 1 only")
    for part in PARTS:  # the params are checked before any copy is written or trial runs
        part_config(params, part, loaded[0], out, out, trials, workers)
    rows = []
    for src, checkpoint in zip(checkpoints, loaded):
        for decay in decays:
            models = out / "models" / f"decay{decay:g}"
            run, _ = copy_with_decay(Path(src), models, decay)
            row: dict[str, Any] = {"run": run, "decay": decay}
            for part in PARTS:
                results = out / "results" / f"decay{decay:g}" / part
                cfg = OmegaConf.create(part_config(params, part, checkpoint, models, results, trials, workers))
                evaluate_from_config(cfg)
                summary = summarize(pd.read_csv(results / run / "trials.csv", keep_default_na=False))
                if part == "validation":
                    row["validation"], row["validation_trials"] = summary["successes"], summary["trials"]
                else:
                    row.update(summary)
            rows.append(row)
    return pd.DataFrame(rows)


def main(argv: Sequence[str] | None = None) -> None:
    from movgrasp.errors import CheckpointError, ConfigError
    from movgrasp.io import write_text

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", action="append", type=Path, default=[], help="a chunked run's checkpoint (repeat)")
    ap.add_argument("--decays", default="0,-0.25,-0.5", help="chunk_decay values, the trained one first (default: 0,-0.25,-0.5)")
    ap.add_argument("--params", type=Path, default=Path("params.yaml"), help="the composed params (eval, validation, world, models)")
    ap.add_argument("--trials", type=int, default=0, help="Table I trials per cell (0: the params' own)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: the params' eval.workers)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    try:
        if not args.checkpoint:
            raise ValueError("--checkpoint: give at least one")
        if args.trials < 0:
            raise ValueError(f"--trials {args.trials}: must be >= 0")
        decays = _decays(args.decays)
        if not args.params.is_file():
            raise ValueError(f"--params {args.params}: no such file")
        params = yaml.safe_load(args.params.read_text())
        if not isinstance(params, dict):
            raise ValueError(f"--params {args.params}: not a mapping")
        table = run_study(args.checkpoint, decays, params, args.out, args.trials, args.workers)
    except (ValueError, ConfigError, CheckpointError) as exc:
        raise SystemExit(f"chunk_decay: {exc}") from None
    chosen = choose(table, decays)
    table.assign(chosen=[chosen[r] == d for r, d in zip(table.run, table.decay)]).to_csv(args.out / "chunk_decay.csv", index=False)
    text = markdown(table, chosen)
    write_text(args.out / "chunk_decay.md", text)
    print(text, end="", file=sys.stderr)


if __name__ == "__main__":
    main()
