"""Imitation fidelity: how close each policy comes to its own data, before generalisation.

Three tables, each cheap beside the Table I grid:

- **replay ceiling** (``results/replay/replay.csv``, the ``replay`` stage): every training
  sequence sent open loop in the twin in the condition it was made for. A policy that
  played back the right sequence would grasp as often.
- **training conditions**: each run's Table I success at the taught lanes at the
  demonstrated and augmented speeds (``fixed-50/75/100`` for the proposed datasets'
  speed ratios 1, 1.5 and 2), set beside that ceiling. Generalisation to untaught lanes
  and speeds means little while this is far below the ceiling.
- **attention and free-running loss** from ``models/<run>/metrics.json`` (``train``):
  the screen that needs no closed loop.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from movgrasp.vocabulary import run_name

#: Table I conditions whose speeds the proposed datasets contain (50 rpm x ratios 1, 1.5, 2).
TRAINING_CONDITIONS: tuple[str, ...] = ("fixed-50", "fixed-75", "fixed-100")


def replay_summary(replay: pd.DataFrame) -> pd.DataFrame:
    """Successes per dataset, speed ratio and seed kind (teaching / fresh)."""
    if replay.empty:
        return pd.DataFrame(columns=["dataset", "speed_ratio", "seed_kind", "successes", "trials"])
    grouped = replay.groupby(["dataset", "speed_ratio", "seed_kind"], sort=True)["success"]
    return grouped.agg(successes="sum", trials="size").reset_index()


def training_condition_table(trials: pd.DataFrame, task: str, taught_lanes: list[str]) -> pd.DataFrame:
    """Per run: successes at the taught lanes under :data:`TRAINING_CONDITIONS`, per condition and in all."""
    part = trials[(trials["task"] == task) & trials["lane"].isin(taught_lanes) & trials["condition"].isin(TRAINING_CONDITIONS)]
    rows = []
    for (method, model, seed), runs in part.groupby(["method", "model", "seed"], sort=True):
        row = {"run": run_name(method, model, seed)}
        for condition in TRAINING_CONDITIONS:
            cell = runs[runs["condition"] == condition]
            row[f"{condition}_successes"], row[f"{condition}_trials"] = int(cell["success"].sum()), len(cell)
        row["successes"], row["trials"] = int(runs["success"].sum()), len(runs)
        rows.append(row)
    columns = ["run", *(f"{c}_{k}" for c in TRAINING_CONDITIONS for k in ("successes", "trials")), "successes", "trials"]
    return pd.DataFrame(rows, columns=columns)


def run_training_metrics(models_dir: str | Path, runs: list[str]) -> pd.DataFrame:
    """Per run: losses and the attention figures written by ``train`` (NaN where absent)."""
    rows = []
    for run in runs:
        path = Path(models_dir) / run / "metrics.json"
        try:
            metrics = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
        except (json.JSONDecodeError, UnicodeDecodeError):
            metrics = {}
        attention = metrics.get("attention") if isinstance(metrics.get("attention"), dict) else {}
        r2 = attention.get("object_x_r2")
        rows.append({
            "run": run,
            "best_val_loss": metrics.get("best_val_loss", math.nan),
            "val_free_loss": metrics.get("val_free_loss", math.nan),
            "object_x_r2": math.nan if r2 is None else r2,
            "min_tracking_keypoints": attention.get("min_tracking_keypoints", math.nan),
            "mean_object_sensitivity_rad": attention.get("mean_object_sensitivity_rad", math.nan),
        })
    return pd.DataFrame(rows, columns=["run", "best_val_loss", "val_free_loss", "object_x_r2", "min_tracking_keypoints",
                                       "mean_object_sensitivity_rad"])


def _fraction(successes: int, trials: int) -> str:
    return "–" if not trials else f"{successes}/{trials} ({100 * successes / trials:.0f} %)"


def _number(value, digits: int) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def fidelity_markdown(replay: pd.DataFrame, conditions: pd.DataFrame, training: pd.DataFrame) -> str:
    """The three tables as Markdown."""
    out = ["**Replay ceiling**: each training sequence sent open loop in the twin in its own condition "
           "(`results/replay/replay.csv`).", ""]
    if replay.empty:
        out += ["(no replay: run the `replay` stage)", ""]
    else:
        out += ["| dataset | speed ratio | seeds | grasped |", "|---|---:|---|---:|"]
        for _, r in replay.iterrows():
            out.append(f"| {r['dataset']} | {r['speed_ratio']:g} | {r['seed_kind']} | {_fraction(int(r['successes']), int(r['trials']))} |")
        out.append("")
    out += ["**Training conditions**: Table I success at the taught lanes at the speeds the augmented data "
            f"contain ({', '.join(TRAINING_CONDITIONS)}).", ""]
    if conditions.empty:
        out += ["(no Table I trials at the taught lanes)", ""]
    else:
        out += ["| run | " + " | ".join(TRAINING_CONDITIONS) + " | all |", "|---|" + "---:|" * (len(TRAINING_CONDITIONS) + 1)]
        for _, r in conditions.iterrows():
            cells = [_fraction(int(r[f"{c}_successes"]), int(r[f"{c}_trials"])) for c in TRAINING_CONDITIONS]
            out.append(f"| {r['run']} | " + " | ".join(cells) + f" | {_fraction(int(r['successes']), int(r['trials']))} |")
        out.append("")
    out += ["**Attention and losses** (`models/<run>/metrics.json`): object read-out R² of the image features, least "
            "keypoints tracking the object (keypoint encoders), mean object sensitivity [rad] on the slow "
            "demonstrations; best teacher-forced and final free-running validation loss.", "",
            "| run | object read-out R² | tracking keypoints | object sensitivity [rad] | best val loss | free-running val loss |",
            "|---|---:|---:|---:|---:|---:|"]
    for _, r in training.iterrows():
        kp = r["min_tracking_keypoints"]
        out.append(f"| {r['run']} | {_number(r['object_x_r2'], 2)} | {'–' if isinstance(kp, float) and math.isnan(kp) else int(kp)} "
                   f"| {_number(r['mean_object_sensitivity_rad'], 3)} | {_number(r['best_val_loss'], 4)} "
                   f"| {_number(r['val_free_loss'], 4)} |")
    return "\n".join(out) + "\n"


__all__ = ["TRAINING_CONDITIONS", "fidelity_markdown", "replay_summary", "run_training_metrics", "training_condition_table"]
