"""The ``report`` stage: tables, internal-state analysis, figures and ``reports/report.md``.

Reads what ``evaluate`` (``results/<run>/trials.csv``, optional ``rollouts/*.npz``) and
``train`` (``models/<run>/metrics.csv`` and checkpoints) wrote, and the slow teaching
logs for the PCA patterns (paper section V-B). Everything is written into a temporary
folder first and moved into place only when all of it succeeded, so bad input leaves
an earlier report untouched.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from movgrasp.analysis import figures as fig
from movgrasp.analysis.ablations import ablations_markdown, build_ablations, configuration_of, job_overrides
from movgrasp.analysis.choices import departures_markdown, design_departures
from movgrasp.analysis.fidelity import fidelity_markdown, replay_summary, run_training_metrics, training_condition_table
from movgrasp.analysis.selection import select_seeds, selected_trials, selection_markdown
from movgrasp.analysis.pca import PCAResult, ProbeConfig, StateSummary, pca_states, summarise_states
from movgrasp.analysis.tables import (
    PAPER_ROWS,
    TableConfig,
    build_robustness,
    build_table1,
    build_table1_per_seed,
    per_seed_markdown,
    robustness_markdown,
    success_grid,
    table1_latex,
    table1_markdown,
)
from movgrasp.analysis.trials import find_trials, has_collisions, read_trials_files
from movgrasp.data.augmentation import SPEED_RATIOS
from movgrasp.errors import ConfigError, DataFormatError, UpstreamMissingError
from movgrasp.io import write_csv, write_json, write_text
from movgrasp.vocabulary import CONDITIONS, LANES, TAUGHT_LANES, run_name

#: Files the stage writes, relative to the output folder (the DVC outs of ``report``).
OUTPUTS: tuple[str, ...] = (
    "report.md",
    "metrics.json",
    "tables/table1.csv", "tables/table1.md", "tables/table1.tex",
    "tables/table1_per_seed.csv", "tables/table1_per_seed.md",
    "tables/robustness.csv", "tables/robustness.md",
    "tables/internal_states.csv", "tables/internal_states.md", "tables/probe_accuracy.csv",
    "tables/replay_ceiling.csv", "tables/training_conditions.csv", "tables/training_metrics.csv", "tables/fidelity.md",
    "tables/selection.csv", "tables/table1_selected.csv", "tables/table1_selected.md",
    "figures/pca_lstm.png", "figures/pca_ffn.png", "figures/probe_accuracy.png",
    "figures/success_heatmap.png", "figures/training_curves.png", "figures/filmstrip_100rpm.png",
)
SWEEP_OUTPUTS: tuple[str, ...] = ("tables/sweep_summary.csv", "tables/sweep_summary.md", "tables/ablations.csv", "tables/ablations.md")


@dataclass
class PCAConfig:
    """The PCA patterns and which policies are analysed (``report.pca``; paper V-B, V-F)."""

    enabled: bool = True                  # false: skip the PCA, probes and their figures
    source: str = "slow"                  # teach set (folder of paths.raw) the patterns are made from
    speed_ratios: list[float] = field(default_factory=lambda: list(SPEED_RATIOS))  # 50, 75, 100 rpm
    delay_steps: int = 0                  # phase of every pattern
    lanes: list[str] = field(default_factory=lambda: list(TAUGHT_LANES))  # the taught lanes
    base_rpm: float = 50.0                # belt speed of the slow demonstrations (ratio 1)
    length: int = 140                     # steps per pattern (end padded, masked)
    crop_delayed_tail: bool = True        # as augment.crop_delayed_tail
    n_components: int = 3                 # principal components plotted
    include_padding: bool = False         # also use the states at padded steps after a pattern ends
    checkpoint_names: list[str] = field(default_factory=lambda: ["best.ckpt", "last.ckpt"])  # first found is used
    recurrent_kinds: list[str] = field(default_factory=lambda: ["lstm", "gru"])   # pca_lstm.png, at least one required
    feedforward_kinds: list[str] = field(default_factory=lambda: ["ffn", "tdnn"])  # pca_ffn.png


@dataclass
class ReportConfig:
    """The ``report`` stage (``conf/report/default.yaml`` plus ``paths``)."""

    results_dir: str = "results"          # evaluate outputs: <run>/trials.csv
    models_dir: str = "models"            # train outputs: <run>/metrics.csv and checkpoints
    raw_dir: str = "data/raw"             # teach outputs (PCA patterns)
    out_dir: str = "reports"              # where tables/, figures/ and report.md go
    sweep_dir: str | None = None          # summarise every */trials.csv below this folder instead
    runs: list[str] = field(default_factory=list)  # run names expected in results_dir; empty = every subfolder
    taught_lanes: list[str] = field(default_factory=lambda: list(TAUGHT_LANES))
    lanes: list[str] = field(default_factory=lambda: list(LANES))
    fps: float = 10.0                     # control rate [Hz]
    comparison_margin: float = 0.05       # differences below this are read as "about equal"
    design_file: str | None = "conf/design/project.yaml"  # this project's departures from the paper config; null: none listed
    tables: TableConfig = field(default_factory=TableConfig)
    pca: PCAConfig = field(default_factory=PCAConfig)
    probe: ProbeConfig = field(default_factory=ProbeConfig)
    figures: fig.FigureConfig = field(default_factory=fig.FigureConfig)


@dataclass
class PolicyStates:
    """Internal states of one checkpoint on the PCA patterns."""

    run: str
    method: str
    model: str
    seed: int
    kind: str
    states: np.ndarray        # float [N, T, D]
    mask: np.ndarray          # bool [N, T]
    speed_labels: list[str]   # per pattern, e.g. "50 rpm"
    lane_labels: list[str]
    summary: StateSummary | None = None
    pca: PCAResult | None = None


# ----------------------------------------------------------------------------- inputs


def locate_trials(cfg: ReportConfig) -> list[Path]:
    """The trials files to read: every ``*/trials.csv`` of a sweep, the listed runs, or every run folder."""
    if cfg.sweep_dir:
        found = find_trials(cfg.sweep_dir)
        if not found:
            raise DataFormatError(f"{cfg.sweep_dir}: no */trials.csv below this sweep folder (report.sweep_dir)")
        return found
    results = Path(cfg.results_dir)
    if cfg.runs:
        return [results / run / "trials.csv" for run in cfg.runs]
    if not results.is_dir():
        raise UpstreamMissingError(str(results), "evaluate")
    found = sorted(results.glob("*/trials.csv"))
    if not found:
        raise UpstreamMissingError(str(results / "<run>" / "trials.csv"), "evaluate")
    return found


def pca_patterns(cfg: ReportConfig):
    """The paper's 9 patterns (V-B step 1): ``pca.speed_ratios`` x the taught lanes, by augmentation.

    Returns ``(images [N, T, H, W, 3], joints [N, T, 5], mask [N, T], speed_labels, lane_labels)``.
    """
    from movgrasp.data.augmentation import augmentation_grid
    from movgrasp.data.episode import list_episodes, read_episode

    pcfg = cfg.pca
    folder = Path(cfg.raw_dir) / pcfg.source
    if not folder.is_dir():
        raise UpstreamMissingError(str(folder), "teach")
    chosen = {}
    for path in list_episodes(folder):
        episode = read_episode(path)
        lane = episode.meta.get("lane")
        if lane in pcfg.lanes and lane not in chosen:
            chosen[lane] = episode
    missing = [lane for lane in pcfg.lanes if lane not in chosen]
    if missing:
        raise DataFormatError(f"{folder}: no teaching log for lane(s) {missing} (report.pca.lanes)")
    episodes = [chosen[lane] for lane in pcfg.lanes]
    grid = augmentation_grid([e.length for e in episodes], [float(r) for r in pcfg.speed_ratios],
                             [int(pcfg.delay_steps)], pcfg.length, pcfg.crop_delayed_tail,
                             key="report.pca", length_key="report.pca.length")
    images = np.stack([episodes[g.source].images[g.steps] for g in grid])
    joints = np.stack([episodes[g.source].joints[g.steps] for g in grid])
    mask = np.stack([g.mask for g in grid])
    speed_labels = [f"{pcfg.base_rpm * g.speed_ratio:g} rpm" for g in grid]
    lane_labels = [pcfg.lanes[g.source] for g in grid]
    return images, joints, mask, speed_labels, lane_labels


def find_checkpoint(cfg: ReportConfig, run: str) -> Path | None:
    for name in cfg.pca.checkpoint_names:
        path = Path(cfg.models_dir) / run / name
        if path.is_file():
            return path
    return None


def collect_states(checkpoint: Path, images: np.ndarray, joints: np.ndarray) -> tuple[str, np.ndarray]:
    """Run the patterns open-loop through a policy (V-B step 2); return (model kind, states [N, T, D])."""
    from movgrasp.models import Policy

    policy = Policy.from_checkpoint(checkpoint)
    kind = policy.kind
    n, steps = images.shape[:2]
    policy.reset(batch_size=n)
    states = []
    for t in range(steps):
        policy.step(images[:, t], joints[:, t])
        states.append(np.asarray(policy.state, dtype=np.float64).reshape(n, -1))
    return kind, np.stack(states, axis=1)


# ----------------------------------------------------------------------------- analysis


def analyse_states(cfg: ReportConfig, trials: pd.DataFrame) -> list[PolicyStates]:
    """States, PCA and probe summary of every evaluated policy with a checkpoint."""
    policies = trials[["method", "model", "seed"]].drop_duplicates().sort_values(["method", "model", "seed"])
    found = [(r.method, r.model, int(r.seed), find_checkpoint(cfg, run_name(r.method, r.model, r.seed)))
             for r in policies.itertuples()]
    found = [f for f in found if f[3] is not None]
    if not found:
        names = ", ".join(cfg.pca.checkpoint_names)
        raise UpstreamMissingError(f"{cfg.models_dir}/<run>/{{{names}}} for the PCA (report.pca)", "train")
    images, joints, mask, speed_labels, lane_labels = pca_patterns(cfg)
    used_mask = np.ones_like(mask) if cfg.pca.include_padding else mask
    out = []
    for method, model, seed, checkpoint in found:
        kind, states = collect_states(checkpoint, images, joints)
        if kind not in cfg.pca.recurrent_kinds + cfg.pca.feedforward_kinds:
            continue
        out.append(PolicyStates(run_name(method, model, seed), method, model, seed, kind, states, used_mask,
                                speed_labels, lane_labels))
    if not any(p.kind in cfg.pca.recurrent_kinds for p in out):
        kinds = sorted({p.kind for p in out})
        raise DataFormatError(
            f"{cfg.models_dir}: no recurrent policy for the PCA (need a checkpoint of kind "
            f"{cfg.pca.recurrent_kinds}, found {kinds or 'none'}) (report.pca.recurrent_kinds)"
        )
    for item in out:
        item.summary = summarise_states(item.states, speed_labels, lane_labels, used_mask, cfg.probe)
        item.pca = pca_states(item.states, used_mask, cfg.pca.n_components)
    return out


def internal_states_table(items: list[PolicyStates], primary: str = "lstm") -> pd.DataFrame:
    rows = []
    order = {key: i for i, key in enumerate(_policy_order({(p.method, p.model) for p in items}, primary))}
    for p in sorted(items, key=lambda p: (order[(p.method, p.model)], p.seed)):
        s = p.summary
        rows.append({"method": p.method, "model": p.model, "seed": p.seed, "kind": p.kind,
                     "state_dim": int(p.states.shape[2]),
                     "explained_variance_3pc": float(np.sum(p.pca.explained_variance_ratio)),
                     "silhouette_speed": s.silhouette_speed, "silhouette_lane": s.silhouette_lane,
                     "probe_speed_mean": s.mean_probe_speed, "probe_lane_mean": s.mean_probe_lane,
                     "probe_speed_final": _last_finite(s.probe_speed), "probe_lane_final": _last_finite(s.probe_lane),
                     "chance_speed": s.chance_speed, "chance_lane": s.chance_lane})
    return pd.DataFrame(rows)


def _last_finite(curve: np.ndarray) -> float:
    finite = curve[np.isfinite(curve)]
    return float(finite[-1]) if len(finite) else math.nan


def probe_table(items: list[PolicyStates], fps: float) -> pd.DataFrame:
    rows = []
    for p in items:
        for t, (a, b) in enumerate(zip(p.summary.probe_speed, p.summary.probe_lane)):
            rows.append({"method": p.method, "model": p.model, "seed": p.seed, "step": t, "time": t / fps,
                         "probe_speed": a, "probe_lane": b})
    return pd.DataFrame(rows, columns=["method", "model", "seed", "step", "time", "probe_speed", "probe_lane"])


def _fmt(value: float, digits: int = 2) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def internal_states_markdown(table: pd.DataFrame, cfg: ReportConfig) -> str:
    cv = ("held out by the other factor (speed probe trained on two lanes, tested on the third)"
          if cfg.probe.cv == "grouped" else f"{cfg.probe.folds}-fold stratified")
    out = ["**Internal states on the PCA patterns** (paper V-B): silhouette of all state points grouped by speed "
           f"and by lane (-1..1), and linear-probe accuracy ({cv}; mean over time and at the last step).", "",
           "| method | model | seed | kind | D | var. 3 PCs | silh. speed | silh. lane | probe speed | probe lane | "
           "speed at end | lane at end | chance |",
           "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for _, r in table.iterrows():
        out.append(f"| {r['method']} | {r['model']} | {r['seed']} | {r['kind']} | {r['state_dim']} | "
                   f"{100 * r['explained_variance_3pc']:.0f} % | {_fmt(r['silhouette_speed'])} | {_fmt(r['silhouette_lane'])} | "
                   f"{_fmt(r['probe_speed_mean'])} | {_fmt(r['probe_lane_mean'])} | {_fmt(r['probe_speed_final'])} | "
                   f"{_fmt(r['probe_lane_final'])} | {_fmt(r['chance_speed'])} |")
    if table.empty:
        out.append("| – |" + " – |" * 12)
    return "\n".join(out) + "\n"


def _policy_order(keys, primary: str):
    return sorted(keys, key=lambda k: (k[1] != primary, k[0] != "proposed", k[0] != "conventional", k[0], k[1]))


def _pca_panels(items: list[PolicyStates], kinds: list[str], primary: str) -> list[fig.PCAPanel]:
    first = {}
    for p in sorted(items, key=lambda p: p.seed):
        if p.kind in kinds:
            first.setdefault((p.method, p.model), p)
    panels = []
    for index, key in enumerate(_policy_order(first, primary)):
        p = first[key]
        panels.append(fig.PCAPanel(f"({chr(ord('a') + index)}) {p.method} {p.model} (seed {p.seed})",
                                   p.pca, p.speed_labels, p.lane_labels, p.mask))
    return panels


def mean_probe_curves(items: list[PolicyStates], primary: str) -> dict[str, StateSummary]:
    groups: dict[tuple[str, str], list[PolicyStates]] = {}
    for p in items:
        groups.setdefault((p.method, p.model), []).append(p)
    out = {}
    for key in _policy_order(groups, primary):
        members = groups[key]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            speed = np.nanmean(np.stack([m.summary.probe_speed for m in members]), axis=0) if len(members) > 1 else members[0].summary.probe_speed
            lane = np.nanmean(np.stack([m.summary.probe_lane for m in members]), axis=0) if len(members) > 1 else members[0].summary.probe_lane
        first = members[0].summary
        label = f"{key[0]}-{key[1]}" + (f" (mean of {len(members)} seeds)" if len(members) > 1 else "")
        out[label] = StateSummary(first.silhouette_speed, first.silhouette_lane, speed, lane,
                                  first.chance_speed, first.chance_lane)
    return out


def find_filmstrip(trial_files: list[Path], cfg: ReportConfig, primary: str):
    """A successful trial at ``figures.filmstrip_condition`` from any ``<run>/rollouts/*.npz``.

    Prefers proposed runs of the primary model. Returns ``(images, caption, path)`` or None.
    """
    candidates = []
    for trials in trial_files:
        for path in sorted((trials.parent / "rollouts").glob("*.npz")):
            candidates.append(path)
    preferred = sorted(candidates, key=lambda p: (not p.parent.parent.name.startswith(f"proposed-{primary}"), str(p)))
    for path in preferred:
        try:
            with np.load(path, allow_pickle=False) as data:
                if "images" not in data or "meta" not in data:
                    continue
                meta = json.loads(str(data["meta"]))
                if not (meta.get("success") in (True, 1) and meta.get("condition") == cfg.figures.filmstrip_condition):
                    continue
                images = np.asarray(data["images"])
        except (OSError, ValueError, json.JSONDecodeError) as exc:
            raise DataFormatError(f"{path}: unreadable rollout ({' '.join(str(exc).split())})") from None
        if images.dtype != np.uint8 or images.ndim != 4 or images.shape[-1] != 3 or len(images) == 0:
            raise DataFormatError(f"{path}: key 'images' must be uint8 [T, H, W, 3], got {images.dtype} {list(images.shape)}")
        grasp = meta.get("grasp_time")
        caption = (f"{path.parent.parent.name}: successful grasp, {meta.get('condition')}, lane {meta.get('lane')}"
                   + (f", grasped at {float(grasp):.1f} s" if isinstance(grasp, (int, float)) else ""))
        return images, caption, path
    return None


# ----------------------------------------------------------------------------- reading


def _pooled(table: pd.DataFrame, method: str, model: str, positions: str, conditions=None) -> tuple[int, int]:
    rows = table[(table["method"] == method) & (table["model"] == model) & (table["positions"] == positions)]
    if conditions is not None:
        rows = rows[rows["condition"].isin(conditions)]
    return int(rows["successes"].sum()), int(rows["trials"].sum())


def _rate_text(successes: int, trials: int, confidence: float) -> str:
    from movgrasp.analysis.stats import wilson_interval

    if trials == 0:
        return "no trials"
    low, high = wilson_interval(successes, trials, confidence)
    return f"{100 * successes / trials:.0f} % [{100 * low:.0f}–{100 * high:.0f}] ({successes}/{trials})"


def reading(table: pd.DataFrame, robustness: pd.DataFrame, states: pd.DataFrame, cfg: ReportConfig) -> list[str]:
    """Bullet points read off the measured numbers (nothing here is fixed in advance)."""
    tc = cfg.tables
    primary = tc.primary_model
    level = f"{100 * tc.confidence:.0f} %"
    lines = []
    for letter, method, positions, label in PAPER_ROWS:
        rows = table[(table["row"] == letter) & (table["trials"] > 0)]
        if rows.empty:
            lines.append(f"Row ({letter}) {label}: not measured (no {method}-{primary} trials at {positions} lanes).")
            continue
        inside = rows[(rows["paper_success_rate"] >= rows["ci_low"] - 1e-12) & (rows["paper_success_rate"] <= rows["ci_high"] + 1e-12)]
        outside = rows.drop(inside.index)
        s, n = _pooled(table, method, primary, positions)
        text = (f"Row ({letter}) {label}: pooled {_rate_text(s, n, tc.confidence)}; the paper's value lies inside our "
                f"{level} interval in {len(inside)} of {len(rows)} measured cells")
        if not outside.empty:
            cells = ", ".join(f"{r['condition']} {100 * r['success_rate']:.0f} % vs {100 * r['paper_success_rate']:.0f} %"
                              for _, r in outside.iterrows())
            text += f"; it differs at {cells}"
        lines.append(text + ".")
    ps, pn = _pooled(table, "proposed", primary, "untaught")
    cs, cn = _pooled(table, "conventional", primary, "untaught")
    if pn and cn:
        from movgrasp.analysis.stats import wilson_interval

        p_low, p_high = wilson_interval(ps, pn, tc.confidence)
        c_low, c_high = wilson_interval(cs, cn, tc.confidence)
        if p_low > c_high:
            verdict = "the twin shows the paper's gap: proposed above conventional with non-overlapping intervals"
        elif c_low > p_high:
            verdict = "the twin shows the opposite of the paper: conventional above proposed"
        else:
            verdict = "the intervals overlap, so the twin does not show the paper's gap at this number of trials"
        lines.append(f"Untaught positions, {primary}: proposed {_rate_text(ps, pn, tc.confidence)} vs conventional "
                     f"{_rate_text(cs, cn, tc.confidence)} (paper: 100 % vs 0 %); {verdict}.")
    untaught_speeds = [c for c in tc.conditions if c in ("fixed-68", "fixed-88")]
    taught_speeds = [c for c in tc.conditions if c in ("fixed-50", "fixed-75", "fixed-100")]
    changes = [c for c in tc.conditions if not c.startswith("fixed-")]
    for method in ("proposed", "conventional"):
        parts = []
        for name, group in (("at 50/75/100 rpm", taught_speeds), ("at the untaught 68/88 rpm", untaught_speeds),
                            ("under speed changes", changes)):
            s = sum(_pooled(table, method, primary, pos, group)[0] for pos in ("taught", "untaught"))
            n = sum(_pooled(table, method, primary, pos, group)[1] for pos in ("taught", "untaught"))
            if n:
                parts.append(f"{name} {_rate_text(s, n, tc.confidence)}")
        if parts:
            lines.append(f"{method.capitalize()}-{primary}, all lanes: " + "; ".join(parts) + ".")
    for task in tc.robustness_tasks:
        rows = robustness[(robustness["task"] == task) & (robustness["model"] == primary)]
        for _, r in rows.iterrows():
            shares = {k[len("share_"):]: r[k] for k in r.index if k.startswith("share_") and r[k] > 0}
            common = max(shares, key=shares.get) if shares else None
            paper = f"; paper: {r['paper_note']}" if r["paper_note"] else ""
            fail = f"; most common failure: {common} ({100 * shares[common]:.0f} % of trials)" if common else ""
            lines.append(f"{task}, {r['method']}-{r['model']}, {r['object']}: "
                         f"{_rate_text(int(r['successes']), int(r['trials']), tc.confidence)}{fail}{paper}.")
    lines += _reading_states(states, cfg)
    return lines


def _reading_states(states: pd.DataFrame, cfg: ReportConfig) -> list[str]:
    if states.empty:
        return []
    margin = cfg.comparison_margin
    primary = cfg.tables.primary_model
    means = states.groupby(["method", "model", "kind"])[
        ["silhouette_speed", "silhouette_lane", "probe_speed_mean", "probe_lane_mean", "chance_speed", "chance_lane"]
    ].mean()
    lines = []

    def compare(a: float, b: float) -> str:
        if math.isnan(a) or math.isnan(b):
            return "not comparable with"
        if a > b + margin:
            return "higher than"
        if a < b - margin:
            return "lower than"
        return "about equal to"

    key_p = next((k for k in means.index if k[0] == "proposed" and k[1] == primary), None)
    key_c = next((k for k in means.index if k[0] == "conventional" and k[1] == primary), None)
    if key_p and key_c:
        p, c = means.loc[key_p], means.loc[key_c]
        lines.append(
            f"Internal states ({primary}, mean over seeds): speed is decoded across lanes with accuracy "
            f"{p['probe_speed_mean']:.2f} (proposed) vs {c['probe_speed_mean']:.2f} (conventional), chance "
            f"{p['chance_speed']:.2f}; proposed is {compare(p['probe_speed_mean'], c['probe_speed_mean'])} conventional. "
            f"Silhouette by speed {p['silhouette_speed']:.2f} vs {c['silhouette_speed']:.2f}, by lane "
            f"{p['silhouette_lane']:.2f} vs {c['silhouette_lane']:.2f}. The paper reads its Fig. 5 as speed and position "
            "separated in the proposed LSTM and mixed in the conventional one."
        )
    for key in means.index:
        if key[2] not in cfg.pca.feedforward_kinds:
            continue
        f = means.loc[key]
        speed_vs_chance = compare(f["probe_speed_mean"], f["chance_speed"])
        lane_vs_chance = compare(f["probe_lane_mean"], f["chance_lane"])
        lines.append(
            f"{key[0]}-{key[1]} ({key[2]}, named layer): speed probe {f['probe_speed_mean']:.2f} ({speed_vs_chance} chance "
            f"{f['chance_speed']:.2f}), lane probe {f['probe_lane_mean']:.2f} ({lane_vs_chance} chance). The paper's "
            "Fig. 7 shows position separated and speed not; a per-step probe can also read speed from where the object "
            "is at that step, so speed above chance here does not by itself contradict it."
        )
    return lines


# ----------------------------------------------------------------------------- assembly


def _sweep_summary(trials: pd.DataFrame, cfg: ReportConfig) -> pd.DataFrame:
    root = Path(cfg.sweep_dir)
    rows = []
    for source, group in trials.groupby("source", sort=True):
        job, loaded = job_overrides(source, root)
        overrides = " ".join(loaded)
        row = {"job": str(job.relative_to(root)) if job != root and root in job.parents else ".", "trials_file": str(Path(source).relative_to(root)),
               "overrides": overrides,
               "policies": " ".join(sorted({run_name(m, mo, s) for m, mo, s in zip(group["method"], group["model"], group["seed"])})),
               "trials": len(group), "success_rate": float(group["success"].mean())}
        for positions in ("taught", "untaught"):
            part = group[(group["task"] == cfg.tables.table1_task) & (group["positions"] == positions)]
            row[f"table1_{positions}_success_rate"] = float(part["success"].mean()) if len(part) else math.nan
            row[f"table1_{positions}_trials"] = len(part)
        rows.append(row)
    return pd.DataFrame(rows)


def _sweep_attention(trials: pd.DataFrame, configurations: dict[str, str], root: str) -> dict[tuple[str, int], dict]:
    """(configuration, seed) -> the ``attention`` entry of the job's ``models/<run>/metrics.json``, where present."""
    found: dict[tuple[str, int], dict] = {}
    for source, group in trials.groupby("source", sort=True):
        job = job_overrides(source, root)[0]
        for (method, model, seed), _ in group.groupby(["method", "model", "seed"]):
            path = job / "models" / run_name(method, model, seed) / "metrics.json"
            try:
                entry = json.loads(path.read_text(encoding="utf-8")).get("attention") if path.is_file() else None
            except (json.JSONDecodeError, AttributeError, UnicodeDecodeError):
                entry = None  # an unreadable file is shown as no figures, not a failed report
            if isinstance(entry, dict):
                found[(configurations[source], int(seed))] = entry
    return found


def _sweep_markdown(frame: pd.DataFrame) -> str:
    out = ["**Sweep summary**: one line per job (Table I success rates pooled over conditions).", "",
           "| job | overrides | policies | trials | success | Table I taught | Table I untaught |",
           "|---|---|---|---:|---:|---:|---:|"]
    for _, r in frame.iterrows():
        pct = lambda v: "–" if math.isnan(v) else f"{100 * v:.0f} %"  # noqa: E731
        out.append(f"| {r['job']} | {r['overrides'] or '–'} | {r['policies']} | {r['trials']} | {pct(r['success_rate'])} | "
                   f"{pct(r['table1_taught_success_rate'])} (n={r['table1_taught_trials']}) | "
                   f"{pct(r['table1_untaught_success_rate'])} (n={r['table1_untaught_trials']}) |")
    return "\n".join(out) + "\n"


def _metrics(table: pd.DataFrame, states: pd.DataFrame) -> dict[str, Any]:
    metrics: dict[str, Any] = {}
    for (method, model, positions), rows in table.groupby(["method", "model", "positions"]):
        n = int(rows["trials"].sum())
        if n:
            measured = rows[rows["trials"] > 0]
            metrics.setdefault(f"{method}-{model}", {})[positions] = {
                "success_rate": round(float(rows["successes"].sum() / n), 6),
                "min_cell_success_rate": round(float(measured["success_rate"].min()), 6), "trials": n}
    for _, r in states.iterrows():
        entry = metrics.setdefault(f"{r['method']}-{r['model']}", {}).setdefault("internal_states", {})
        entry[f"s{int(r['seed'])}"] = {k: (None if math.isnan(r[k]) else round(float(r[k]), 6))
                                       for k in ("silhouette_speed", "silhouette_lane", "probe_speed_mean", "probe_lane_mean")}
    return metrics


def check_config(cfg: ReportConfig) -> None:
    """Reject a bad ``report`` config before anything is read (errors name the key)."""
    tc = cfg.tables
    if not 0 < tc.confidence < 1:
        raise ConfigError(f"report.tables.confidence must lie in (0, 1), got {tc.confidence}")

    bad = [c for c in tc.conditions if c not in CONDITIONS]
    if bad or not tc.conditions or len(set(tc.conditions)) != len(tc.conditions):
        raise ConfigError(f"report.tables.conditions: {list(tc.conditions)} must be distinct Table I conditions "
                          f"from {list(CONDITIONS)}")
    bad = [lane for lane in cfg.taught_lanes + cfg.lanes + cfg.pca.lanes if lane not in LANES]
    if bad:
        raise ConfigError(f"report lanes {bad} unknown (allowed: {list(LANES)})")
    if cfg.pca.n_components < 1:
        raise ConfigError(f"report.pca.n_components must be >= 1, got {cfg.pca.n_components}")
    if cfg.figures.filmstrip_frames < 1:
        raise ConfigError(f"report.figures.filmstrip_frames must be >= 1, got {cfg.figures.filmstrip_frames}")
    if cfg.probe.cv not in ("grouped", "stratified"):
        raise ConfigError(f"report.probe.cv must be 'grouped' or 'stratified', got {cfg.probe.cv!r}")


def build_report(cfg: ReportConfig) -> dict[str, Any]:
    """Build every output into a temporary folder, then move them into ``cfg.out_dir``.

    Returns a summary (``files`` written, ``notes`` about skipped parts). On any error
    nothing in ``out_dir`` changes.
    """
    check_config(cfg)
    out_dir = Path(cfg.out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out_dir.parent, prefix=f".{out_dir.name}.tmp-"))
    try:
        written, notes = _build_into(cfg, tmp)
        for rel in written:
            target = out_dir / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp / rel, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"files": [str(out_dir / rel) for rel in written], "notes": notes}


def _build_into(cfg: ReportConfig, root: Path) -> tuple[list[str], list[str]]:
    tc = cfg.tables
    fc = cfg.figures
    notes: list[str] = []
    files = locate_trials(cfg)
    trials = read_trials_files(files, cfg.taught_lanes, allow_duplicates=bool(cfg.sweep_dir))
    pooled_ok = not has_collisions(trials)
    written: list[str] = []

    def out(rel: str) -> Path:
        written.append(rel)
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    table_trials = trials if pooled_ok else trials.iloc[0:0]
    if not pooled_ok:
        notes.append("Jobs of this sweep evaluate the same policy more than once (different settings), so Table I "
                     "and the robustness tables are not pooled; see the sweep summary.")
    table = build_table1(table_trials, tc)
    if table["trials"].sum() == 0 and pooled_ok:
        notes.append(f"No trials of task '{tc.table1_task}': Table I is empty.")
    write_csv(out("tables/table1.csv"), table)
    write_text(out("tables/table1.md"), table1_markdown(table, tc))
    write_text(out("tables/table1.tex"), table1_latex(table, tc))
    per_seed = build_table1_per_seed(table_trials, tc)
    write_csv(out("tables/table1_per_seed.csv"), per_seed)
    write_text(out("tables/table1_per_seed.md"), per_seed_markdown(per_seed))
    robustness = build_robustness(table_trials, tc)
    write_csv(out("tables/robustness.csv"), robustness)
    write_text(out("tables/robustness.md"), robustness_markdown(robustness, tc))
    replay_file = Path(cfg.results_dir) / "replay" / "replay.csv"
    replay = replay_summary(pd.read_csv(replay_file) if replay_file.is_file() and not cfg.sweep_dir else pd.DataFrame())
    conditions = training_condition_table(table_trials, tc.table1_task, cfg.taught_lanes)
    training = run_training_metrics(cfg.models_dir, sorted({run_name(m, mo, s) for m, mo, s in
                                                            zip(trials["method"], trials["model"], trials["seed"])}))
    write_csv(out("tables/replay_ceiling.csv"), replay)
    write_csv(out("tables/training_conditions.csv"), conditions)
    write_csv(out("tables/training_metrics.csv"), training)
    fidelity = fidelity_markdown(replay, conditions, training)
    write_text(out("tables/fidelity.md"), fidelity)
    validation_files = [] if cfg.sweep_dir else sorted((Path(cfg.results_dir) / "validation").glob("*/trials.csv"))
    selection = select_seeds(read_trials_files(validation_files, cfg.taught_lanes) if validation_files else pd.DataFrame())
    write_csv(out("tables/selection.csv"), selection)
    selected = build_table1(selected_trials(table_trials, selection), tc) if not selection.empty else table.iloc[0:0]
    write_csv(out("tables/table1_selected.csv"), selected)
    chosen = selection_markdown(selection) + ("\n" + table1_markdown(selected, tc) if not selection.empty else "")
    write_text(out("tables/table1_selected.md"), chosen)
    if cfg.sweep_dir:
        summary = _sweep_summary(trials, cfg)
        write_csv(out("tables/sweep_summary.csv"), summary)
        write_text(out("tables/sweep_summary.md"), _sweep_markdown(summary))
        configurations = {source: configuration_of(job_overrides(source, cfg.sweep_dir)[1]) for source in trials["source"].unique()}
        ablations = build_ablations(trials.assign(configuration=trials["source"].map(configurations)), tc.table1_task,
                                    tc.confidence, _sweep_attention(trials, configurations, cfg.sweep_dir))
        write_csv(out("tables/ablations.csv"), ablations)
        write_text(out("tables/ablations.md"), ablations_markdown(ablations, tc.confidence))

    grids = {f"{m}-{mo}": g for (m, mo), g in
             sorted(success_grid(table_trials, tc, cfg.lanes).items(),
                    key=lambda kv: (kv[0][1] != tc.primary_model, kv[0][0] != "proposed", kv[0]))}
    if grids:
        fig.plot_success_heatmaps(grids, cfg.lanes, tc.conditions, cfg.taught_lanes, out("figures/success_heatmap.png"), fc)
    else:
        fig.plot_placeholder(out("figures/success_heatmap.png"), "no Table I trials to show", fc)

    curves = {}
    for method, model, seed in sorted(set(zip(trials["method"], trials["model"], trials["seed"]))):
        path = Path(cfg.models_dir) / run_name(method, model, seed) / "metrics.csv"
        if path.is_file():
            curves[run_name(method, model, seed)] = fig.read_metrics(path)
    if curves:
        fig.plot_training_curves(curves, out("figures/training_curves.png"), fc)
    else:
        notes.append(f"No training logs ({cfg.models_dir}/<run>/metrics.csv): training curves not drawn.")
        fig.plot_placeholder(out("figures/training_curves.png"), "no training logs (models/<run>/metrics.csv)", fc)

    states_table = pd.DataFrame()
    if cfg.pca.enabled:
        items = analyse_states(cfg, trials)
        states_table = internal_states_table(items, tc.primary_model)
        recurrent = _pca_panels(items, cfg.pca.recurrent_kinds, tc.primary_model)
        fig.plot_pca(recurrent, out("figures/pca_lstm.png"),
                     "Internal state of the recurrent layer on the 9 patterns (cf. paper Fig. 5)", fc)
        feedforward = _pca_panels(items, cfg.pca.feedforward_kinds, tc.primary_model)
        if feedforward:
            fig.plot_pca(feedforward, out("figures/pca_ffn.png"),
                         "Named layer of the feed-forward models on the 9 patterns (cf. paper Fig. 7)", fc)
        else:
            notes.append("No feed-forward checkpoint (ffn/tdnn): pca_ffn.png shows a note only.")
            fig.plot_placeholder(out("figures/pca_ffn.png"), "no feed-forward policy (ffn/tdnn) was evaluated", fc)
        fig.plot_probe_accuracy(mean_probe_curves(items, tc.primary_model), out("figures/probe_accuracy.png"), fc)
        write_csv(out("tables/probe_accuracy.csv"), probe_table(items, cfg.fps))
    else:
        notes.append("The PCA is switched off (report.pca.enabled=false).")
        for rel in ("figures/pca_lstm.png", "figures/pca_ffn.png", "figures/probe_accuracy.png"):
            fig.plot_placeholder(out(rel), "PCA switched off (report.pca.enabled=false)", fc)
        write_csv(out("tables/probe_accuracy.csv"), probe_table([], cfg.fps))
    write_csv(out("tables/internal_states.csv"), states_table)
    write_text(out("tables/internal_states.md"), internal_states_markdown(states_table, cfg))

    film = find_filmstrip(files, cfg, tc.primary_model)
    if film is None:
        notes.append(f"No recorded camera frames of a successful {fc.filmstrip_condition} trial "
                     "(<run>/rollouts/*.npz): filmstrip not drawn.")
        fig.plot_placeholder(out("figures/filmstrip_100rpm.png"),
                             f"no recorded frames of a successful {fc.filmstrip_condition} trial", fc)
    else:
        images, caption, _ = film
        fig.plot_filmstrip(images, caption, out("figures/filmstrip_100rpm.png"), fc)

    write_json(out("metrics.json"), _metrics(table, states_table))
    choices = "" if cfg.sweep_dir or not cfg.design_file else departures_markdown(design_departures(cfg.design_file), cfg.design_file)
    md = _report_markdown(cfg, files, trials, table, per_seed, robustness, states_table, notes, pooled_ok, fidelity, chosen, choices)
    write_text(out("report.md"), md)
    return written, notes


def _report_markdown(cfg, files, trials, table, per_seed, robustness, states, notes, pooled_ok, fidelity, chosen, choices) -> str:
    tc = cfg.tables
    sources = cfg.sweep_dir or cfg.results_dir
    backends = ", ".join(sorted(trials["backend"].unique()))
    policies = sorted({f"{m}-{mo}" for m, mo in zip(trials["method"], trials["model"])})
    parts = [
        "# Results: grasping moving objects with speed and phase augmentation",
        "",
        f"Measured from {len(trials)} trials in {len(files)} trials file(s) under `{sources}` "
        f"(backend: {backends}; policies: {', '.join(policies)}). Each Table I cell pools every training seed "
        f"of a policy; brackets are Wilson {100 * tc.confidence:.0f} % intervals. The paper's numbers "
        "(10 real-robot trials per cell) are shown beside ours.",
        "",
        "## Reading",
        "",
    ]
    parts += [f"- {line}" for line in reading(table, robustness, states, cfg)] or ["- (no measurements)"]
    if notes:
        parts += ["", "Notes:", ""] + [f"- {n}" for n in notes]
    if choices:
        parts += ["", "## Choices: the paper's and this project's", "", choices.rstrip()]
    if cfg.sweep_dir:
        parts += ["", "## Sweep", "", "See [tables/sweep_summary.md](tables/sweep_summary.md) and, per configuration over its "
                  "seeds, [tables/ablations.md](tables/ablations.md)."]
    parts += ["", "## Table I — moving-object grasping (paper V-A)", "", table1_markdown(table, tc),
              "Also as [CSV](tables/table1.csv) and [LaTeX](tables/table1.tex).", "",
              "![Success rate per lane and condition](figures/success_heatmap.png)", "",
              "### Seeds", "", per_seed_markdown(per_seed),
              "### The policy chosen by validation (trial seeds apart from Table I's)", "",
              "One seed per method and model, chosen by closed-loop success on validation trials that Table I "
              "never uses; its Table I trials, which the choice did not see (the table above pools every seed).", "",
              chosen,
              "## Imitation fidelity: the data's ceiling and the training conditions", "", fidelity,
              "## Robustness tasks (paper V-C to V-F)", "", robustness_markdown(robustness, tc),
              "## Internal representation (paper V-B, Fig. 5; V-F, Fig. 7)", "",
              "![PCA of the recurrent state](figures/pca_lstm.png)", "",
              "![PCA of the feed-forward named layer](figures/pca_ffn.png)", "",
              internal_states_markdown(states, cfg),
              "![Probe accuracy over time](figures/probe_accuracy.png)", "",
              "## Training", "", "![Training curves](figures/training_curves.png)", "",
              "## A grasp at 100 rpm", "", "![Filmstrip](figures/filmstrip_100rpm.png)", ""]
    return "\n".join(parts)


# ----------------------------------------------------------------------------- config


_SECTIONS = {"tables": TableConfig, "pca": PCAConfig, "probe": ProbeConfig, "figures": fig.FigureConfig}
#: Keys of the ``report`` group that are set from ``paths``/``runs`` and not in its yaml.
_FROM_PATHS = {"results_dir": "results", "models_dir": "models", "raw_dir": "raw", "out_dir": "reports"}


def _dataclass_from(cls, values: dict, key: str):
    import dataclasses

    if not isinstance(values, dict):
        raise ConfigError(f"{key}: must be a mapping, got {type(values).__name__}")
    allowed = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(allowed))
    if unknown:
        raise ConfigError(f"{key}: unknown keys {unknown} (allowed: {', '.join(sorted(allowed))})")
    kwargs = {}
    for name, value in values.items():
        if isinstance(value, (list, tuple)):
            value = list(value)
        kwargs[name] = value
    return cls(**kwargs)


def report_config_from_dict(values: dict, paths: dict | None = None, runs: Any = None) -> ReportConfig:
    """Build :class:`ReportConfig` from the ``report`` mapping, ``paths`` and the ``runs`` catalogue.

    ``report.out_dir`` (null) defaults to ``paths.reports``, or to ``<sweep_dir>/report``
    when a sweep is summarised. Unknown keys are errors naming ``report.<key>``.
    """
    values = dict(values or {})
    paths = dict(paths or {})
    kwargs: dict[str, Any] = {}
    for name, cls in _SECTIONS.items():
        kwargs[name] = _dataclass_from(cls, dict(values.pop(name, {}) or {}), f"report.{name}")
    for name, path_key in _FROM_PATHS.items():
        if values.get(name) is None:
            values.pop(name, None)
            if path_key in paths:
                kwargs[name] = str(paths[path_key])
    if values.get("sweep_dir") and "out_dir" not in values:
        kwargs["out_dir"] = str(Path(values["sweep_dir"]) / "report")
    if runs:
        kwargs["runs"] = sorted(runs)
    cfg = _dataclass_from(ReportConfig, values, "report")
    for name, value in kwargs.items():
        setattr(cfg, name, value)
    if not isinstance(cfg.fps, (int, float)) or cfg.fps <= 0:
        raise ConfigError(f"report.fps must be a positive number [Hz], got {cfg.fps!r}")
    return cfg
