"""The report's internal-state analysis (paper section V-B): the PCA patterns, each checkpoint's states, their PCA, probe and tables."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from movgrasp.analysis import figures as fig
from movgrasp.analysis.pca import PCAResult, StateSummary, pca_states, summarise_states
from movgrasp.analysis.report_config import ReportConfig
from movgrasp.errors import DataFormatError, UpstreamMissingError
from movgrasp.vocabulary import run_name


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
