"""Design-study table: one row per configuration of a sweep, over its training seeds.

A sweep (``python -m movgrasp.ablate -m seed=0,1,2 key=a,b``) has one Hydra job per
(configuration, seed). Jobs whose overrides differ only in ``seed`` form one
configuration. Per configuration the table gives, for each condition group (taught /
untaught positions × fixed / step / random belt), the mean and spread over seeds of the
success rate and the pooled Wilson interval, each seed's total and worst Table I cell
(a cell is one condition at taught or untaught positions, pooled over lanes).

Two rates split success into its two halves: *perception*, the share of trials in which
the arm reached the object (any outcome but ``no_reach``), and *execution*, the share of
reached objects that ended up held (success / reached). Where the jobs' training metrics
hold attention figures (``models/<run>/metrics.json``, written by the ``train`` stage),
each seed's object read-out R², least tracking keypoints and mean object sensitivity
are listed beside them: the screen that needs no closed loop.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from movgrasp.analysis.stats import wilson_interval
from movgrasp.vocabulary import condition_group

GROUPS: tuple[tuple[str, str], ...] = tuple((p, g) for p in ("taught", "untaught") for g in ("fixed", "step", "random"))
#: Failure labels of trials in which the arm never reached the object.
NOT_REACHED = ("no_reach", "nan_action")
_SEED = re.compile(r"^\+?\+?seed=")


def job_overrides(trials_file: str | Path, root: str | Path) -> tuple[Path, list[str]]:
    """The Hydra job folder of a sweep's trials file and its command-line overrides.

    The job folder is the nearest folder above the file holding ``.hydra/overrides.yaml``
    (read with ``yaml.safe_load``); without one, the file's folder and no overrides.
    """
    import yaml

    root = Path(root)
    job = Path(trials_file).parent
    for folder in [job, *job.parents]:
        if (folder / ".hydra" / "overrides.yaml").is_file():
            try:
                loaded = yaml.safe_load((folder / ".hydra" / "overrides.yaml").read_text(encoding="utf-8")) or []
            except yaml.YAMLError:
                return folder, ["(unreadable overrides.yaml)"]
            return folder, [str(o) for o in loaded] if isinstance(loaded, list) else ["(unreadable overrides.yaml)"]
        if folder == root or root not in folder.parents:
            break
    return job, []


def configuration_of(overrides: Sequence[str]) -> str:
    """A configuration's name: its overrides without ``seed=``, sorted (``baseline`` if none)."""
    kept = sorted(o for o in overrides if not _SEED.match(o))
    return " ".join(kept) or "baseline"


def _pct(v: float) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.0f}"


def _mean_sd(values: list[float]) -> tuple[float, float]:
    clean = [v for v in values if not math.isnan(v)]
    if not clean:
        return math.nan, math.nan
    return float(np.mean(clean)), float(np.std(clean, ddof=1)) if len(clean) > 1 else math.nan


def _attention_text(entry: dict | None) -> str:
    if not entry:
        return "–"
    r2 = entry.get("object_x_r2")
    r2_text = "–" if r2 is None else f"{r2:.2f}"
    return f"{r2_text}/{entry.get('min_tracking_keypoints', '–')}/{entry.get('mean_object_sensitivity_rad', math.nan):.2f}"


def build_ablations(
    trials: pd.DataFrame, task: str = "table1", confidence: float = 0.95, attention: dict | None = None
) -> pd.DataFrame:
    """One row per ``configuration`` column value (see module doc); ``trials`` needs that column.

    ``attention`` maps (configuration, seed) to the run's ``metrics.json`` ``attention`` entry.
    """
    attention = attention or {}
    rows = []
    part = trials[trials["task"] == task]
    for config, runs in part.groupby("configuration", sort=True):
        seeds = sorted(int(s) for s in runs["seed"].unique())
        row: dict = {"configuration": config, "seeds": " ".join(map(str, seeds)),
                     "trials_per_seed": int(len(runs) / len(seeds)),
                     "trials_per_lane_condition": int(runs.groupby(["seed", "condition", "lane"]).size().min())}
        for positions, group in GROUPS:
            cells = runs[(runs["positions"] == positions) & (runs["condition"].map(condition_group) == group)]
            rates = [float(cells[cells["seed"] == s]["success"].mean()) for s in seeds]
            lo, hi = wilson_interval(int(cells["success"].sum()), len(cells), confidence) if len(cells) else (math.nan, math.nan)
            key = f"{positions}_{group}"
            row[f"{key}_mean"] = float(np.mean(rates)) if len(cells) else math.nan
            row[f"{key}_sd"] = float(np.std(rates, ddof=1)) if len(seeds) > 1 and len(cells) else math.nan
            row[f"{key}_low"], row[f"{key}_high"] = lo, hi
        totals = [float(runs[runs["seed"] == s]["success"].mean()) for s in seeds]
        row["total_mean"] = float(np.mean(totals))
        row["total_sd"] = float(np.std(totals, ddof=1)) if len(seeds) > 1 else math.nan
        worst = []
        for s in seeds:
            cells = runs[runs["seed"] == s].groupby(["positions", "condition"])["success"].mean()
            worst.append(f"s{s}: {_pct(float(cells.min()))} % ({cells.idxmin()[1]}, {cells.idxmin()[0]})")
        reached = [float((~runs[runs["seed"] == s]["failure"].fillna("").isin(NOT_REACHED)).mean()) for s in seeds]
        held = [float(runs[runs["seed"] == s]["success"].sum() / max(1, (~runs[runs["seed"] == s]["failure"].fillna("")
                      .isin(NOT_REACHED)).sum())) if r > 0 else math.nan for s, r in zip(seeds, reached)]
        row["reached_mean"], row["reached_sd"] = _mean_sd(reached)
        row["held_given_reached_mean"], row["held_given_reached_sd"] = _mean_sd(held)
        row["attention_per_seed"] = " ".join(f"s{s}: {_attention_text(attention.get((config, s)))}" for s in seeds)
        row["total_per_seed"] = " ".join(f"s{s}: {_pct(t)} %" for s, t in zip(seeds, totals))
        row["worst_cell_per_seed"] = "; ".join(worst)
        rows.append(row)
    return pd.DataFrame(rows)


def ablations_markdown(table: pd.DataFrame, confidence: float = 0.95) -> str:
    """The table as Markdown: mean ± sd over seeds [pooled Wilson interval], in %."""
    head = " | ".join(f"{p} {g}" for p, g in GROUPS)
    out = [f"**Design study**: success rate [%] per condition group, mean ± sd over training seeds "
           f"[pooled Wilson {100 * confidence:.0f} % interval]. *Reached*: trials in which the arm reached the "
           "object; *held | reached*: successes among those; *attention*: object read-out R² / least keypoints "
           "tracking the object / mean object sensitivity [rad], on the slow demonstrations.", "",
           f"| configuration | seeds | trials / (lane, condition) | {head} | total | reached | held \\| reached "
           "| worst cell per seed | attention per seed |",
           "|---|---|---:|" + "---:|" * len(GROUPS) + "---:|---:|---:|---|---|"]
    for _, r in table.iterrows():
        cells = []
        for p, g in GROUPS:
            k = f"{p}_{g}"
            if math.isnan(r[f"{k}_low"]):
                cells.append("–")  # no trials in this group
                continue
            sd = "" if math.isnan(r[f"{k}_sd"]) else f" ± {_pct(r[f'{k}_sd'])}"
            cells.append(f"{_pct(r[f'{k}_mean'])}{sd} [{_pct(r[f'{k}_low'])}–{_pct(r[f'{k}_high'])}]")
        def mean_sd(key: str) -> str:
            sd = "" if math.isnan(r[f"{key}_sd"]) else f" ± {_pct(r[f'{key}_sd'])}"
            return f"{_pct(r[f'{key}_mean'])}{sd}"

        out.append(f"| `{r['configuration']}` | {r['seeds']} | {r['trials_per_lane_condition']} | " + " | ".join(cells)
                   + f" | {mean_sd('total')} | {mean_sd('reached')} | {mean_sd('held_given_reached')} "
                   f"| {r['worst_cell_per_seed']} | {r['attention_per_seed']} |")
    return "\n".join(out) + "\n"
