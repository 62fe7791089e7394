"""Choosing one policy among training seeds by closed loop, honestly.

The ``validate`` stage runs each run's checkpoint on the Table I grid with trial seeds
apart from Table I's (``validation.seed_base``, 200000+), as robomimic selects policies by
rollouts. Per (method, model) the seed with the most validation successes is chosen
(ties: the lower seed), and its Table I trials, which the choice never saw, are
tabulated beside the pooled table. Both are labelled: the pooled table says what the
method gives over seeds, the selected one what a user who validates before deploying gets.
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
        best = group.sort_values(["validation_successes", "seed"], ascending=[False, True]).index[0]
        scores.loc[best, "selected"] = True
    scores["validation_successes"] = scores["validation_successes"].astype(int)
    return scores[list(SELECTION_COLUMNS)]


def selected_trials(trials: pd.DataFrame, selection: pd.DataFrame) -> pd.DataFrame:
    """The rows of ``trials`` that belong to the selected seeds."""
    chosen = selection[selection["selected"]][["method", "model", "seed"]]
    return trials.merge(chosen, on=["method", "model", "seed"], how="inner")


def selection_markdown(selection: pd.DataFrame) -> str:
    if selection.empty:
        return "(no validation trials: run the `validate` stage)\n"
    out = ["| method | model | seed | validation successes | chosen |", "|---|---|---:|---:|---|"]
    for _, r in selection.iterrows():
        out.append(f"| {r['method']} | {r['model']} | {int(r['seed'])} | {int(r['validation_successes'])}/"
                   f"{int(r['validation_trials'])} | {'**yes**' if r['selected'] else ''} |")
    return "\n".join(out) + "\n"


__all__ = ["SELECTION_COLUMNS", "select_seeds", "selected_trials", "selection_markdown"]
