"""Choosing one policy among training seeds and saved epochs by closed loop, honestly.

The ``validate`` stage runs each run's candidate checkpoints on the Table I grid with trial
seeds apart from Table I's (``validation.seed_base``, 200000+), as robomimic selects policies
by rollouts, and keeps the best as the run's checkpoint (``checkpoints.csv``). Per (method,
model) the seed whose chosen checkpoint has the most validation successes is chosen (ties:
the lower seed), and its Table I trials, which no choice saw, are tabulated beside the
pooled table. Both are labelled: the pooled table says what the
method gives over seeds, the selected one what a user who validates before deploying gets.

A seed ensemble (the ``ensemble`` stage: the seeds stepped together; a negative ``seed``, which no
training run has) is one more candidate of its (method, model), scored on the same validation
trials; on a tie a single seed is chosen, the cheaper policy to run.
"""

from __future__ import annotations

import pandas as pd

SELECTION_COLUMNS = ("method", "model", "seed", "validation_successes", "validation_trials", "selected")


def select_seeds(validation: pd.DataFrame) -> pd.DataFrame:
    """One row per (method, model, seed) with its validation score; ``selected`` marks each group's best."""
    if validation.empty:
        return pd.DataFrame(columns=list(SELECTION_COLUMNS))
    scores = (validation.groupby(["method", "model", "seed"], sort=True)["success"]
              .agg(validation_successes="sum", validation_trials="size").reset_index())
    scores["selected"] = False
    for _, group in scores.groupby(["method", "model"], sort=True):
        order = group.assign(ensemble=group["seed"] < 0)
        best = order.sort_values(["validation_successes", "ensemble", "seed"], ascending=[False, True, True]).index[0]
        scores.loc[best, "selected"] = True
    scores["validation_successes"] = scores["validation_successes"].astype(int)
    return scores[list(SELECTION_COLUMNS)]


def selected_trials(trials: pd.DataFrame, selection: pd.DataFrame) -> pd.DataFrame:
    """The rows of ``trials`` that belong to the selected seeds."""
    chosen = selection[selection["selected"]][["method", "model", "seed"]]
    return trials.merge(chosen, on=["method", "model", "seed"], how="inner")


CHOICE_COLUMNS = ("run", "checkpoint", "chunk_decay", "epochs", "successes", "trials", "chosen")


def read_checkpoint_choices(files: list) -> pd.DataFrame:
    """The validate stage's ``checkpoints.csv`` of each run (``<run>/checkpoints.csv``), with a ``run`` column."""
    from pathlib import Path

    frames = [pd.read_csv(f).assign(run=Path(f).parent.name) for f in files]
    if not frames:
        return pd.DataFrame(columns=list(CHOICE_COLUMNS))
    return pd.concat(frames, ignore_index=True)[list(CHOICE_COLUMNS)]


def checkpoint_choices_markdown(choices: pd.DataFrame) -> str:
    """One line per run: every candidate's validation successes, the chosen one in bold.

    A candidate run at another ``chunk_decay`` than the run's trained one (its first row) is named
    ``<checkpoint> @ chunk_decay <d>``.
    """
    if choices.empty:
        return ""

    def label(r, trained: float) -> str:
        return r.checkpoint if r.chunk_decay == trained else f"{r.checkpoint} @ chunk_decay {r.chunk_decay:g}"

    out = ["| run | candidates: validation successes (epochs) | chosen |", "|---|---|---|"]
    for run, group in choices.groupby("run", sort=True):
        trained = group["chunk_decay"].iloc[0]
        cells = [("**{}**" if r.chosen else "{}").format(f"{label(r, trained)} {int(r.successes)}/{int(r.trials)} ({int(r.epochs)})")
                 for r in group.itertuples()]
        chosen = next(r for r in group.itertuples() if r.chosen)
        out.append(f"| {run} | {' · '.join(cells)} | {label(chosen, trained)} |")
    return "\n".join(out) + "\n"


def selection_markdown(selection: pd.DataFrame) -> str:
    if selection.empty:
        return "(no validation trials: run the `validate` stage)\n"
    out = ["| method | model | seed | validation successes | chosen |", "|---|---|---:|---:|---|"]
    for _, r in selection.iterrows():
        seed = "ensemble" if int(r["seed"]) < 0 else int(r["seed"])
        out.append(f"| {r['method']} | {r['model']} | {seed} | {int(r['validation_successes'])}/"
                   f"{int(r['validation_trials'])} | {'**yes**' if r['selected'] else ''} |")
    return "\n".join(out) + "\n"


__all__ = ["CHOICE_COLUMNS", "SELECTION_COLUMNS", "checkpoint_choices_markdown", "read_checkpoint_choices", "select_seeds", "selected_trials",
           "selection_markdown"]
