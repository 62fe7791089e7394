"""The ``report`` stage: tables, internal-state analysis, figures and ``reports/report.md``.

Reads what ``evaluate`` (``results/<run>/trials.csv``, optional ``rollouts/*.npz``) and
``train`` (``models/<run>/metrics.csv`` and checkpoints) wrote, and the slow teaching
logs for the PCA patterns (paper section V-B). Everything is written into a temporary
folder first and moved into place only when all of it succeeded, so bad input leaves
an earlier report untouched.

The config is :mod:`movgrasp.analysis.report_config`, the internal-state analysis
:mod:`movgrasp.analysis.states`, and the report's prose :mod:`movgrasp.analysis.reading`.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from movgrasp.analysis import figures as fig
from movgrasp.analysis import generalisation as gen
from movgrasp.analysis.ablations import ablations_markdown, build_ablations, configuration_of, job_overrides
from movgrasp.analysis.choices import departures_markdown, design_departures
from movgrasp.analysis.fidelity import fidelity_markdown, replay_summary, run_training_metrics, training_condition_table
from movgrasp.analysis.reading import reading
from movgrasp.analysis.report_config import ReportConfig, check_config
from movgrasp.analysis.selection import (
    checkpoint_choices_markdown,
    read_checkpoint_choices,
    select_seeds,
    selected_trials,
    selection_markdown,
)
from movgrasp.analysis.states import (
    _pca_panels,
    analyse_states,
    internal_states_markdown,
    internal_states_table,
    mean_probe_curves,
    probe_table,
)
from movgrasp.analysis.tables import (
    build_robustness,
    build_table1,
    build_table1_per_seed,
    per_seed_markdown,
    robustness_markdown,
    success_grid,
    table1_latex,
    table1_markdown,
)
from movgrasp.analysis.trials import find_trials, has_collisions, read_trials, read_trials_files
from movgrasp.errors import DataFormatError, UpstreamMissingError
from movgrasp.io import write_csv, write_json, write_text
from movgrasp.vocabulary import CEILING_DIR, run_name


#: Files the stage writes, relative to the output folder (the DVC outs of ``report``).
OUTPUTS: tuple[str, ...] = (
    "report.md",
    "metrics.json",
    "tables/table1.csv", "tables/table1.md", "tables/table1.tex",
    "tables/table1_per_seed.csv", "tables/table1_per_seed.md",
    "tables/robustness.csv", "tables/robustness.md",
    "tables/internal_states.csv", "tables/internal_states.md", "tables/probe_accuracy.csv",
    "tables/replay_ceiling.csv", "tables/training_conditions.csv", "tables/training_metrics.csv", "tables/fidelity.md",
    "tables/selection.csv", "tables/table1_selected.csv", "tables/table1_selected.md", "tables/table1_ensembles.csv",
    "figures/pca_lstm.png", "figures/pca_ffn.png", "figures/probe_accuracy.png",
    "figures/success_heatmap.png", "figures/training_curves.png", "figures/filmstrip.png",
    "tables/generalisation_cells.csv", "tables/generalisation_curves.csv", "tables/generalisation.md",
    "figures/generalisation_maps.png", "figures/generalisation_curves.png",
)
SWEEP_OUTPUTS: tuple[str, ...] = ("tables/sweep_summary.csv", "tables/sweep_summary.md", "tables/ablations.csv", "tables/ablations.md")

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
    found = sorted(p for p in results.glob("*/trials.csv") if p.parent.name != CEILING_DIR)  # the ceiling is no run
    if not found:
        raise UpstreamMissingError(str(results / "<run>" / "trials.csv"), "evaluate")
    return found

def run_files(folder: Path, name: str, runs: list[str] | tuple[str, ...]) -> list[Path]:
    """``<folder>/<run>/<name>`` of the configured ``runs`` that have one, or of every run folder
    if none are configured: a folder left by a run no longer in ``runs`` is not read."""
    if runs:
        return [p for p in (folder / run / name for run in runs) if p.is_file()]
    return sorted(folder.glob(f"*/{name}"))


def find_filmstrip(trial_files: list[Path], cfg: ReportConfig, primary: str):
    """A successful trial from any ``<run>/rollouts/*.npz``, preferably at ``figures.filmstrip_condition``.

    The evaluate stage keeps the frames of one successful trial per task, the first one, so the
    preferred condition may not be among them; then another recorded successful trial is shown,
    and the caption names its condition. Prefers the condition, then proposed runs of the primary
    model, then Table I trials. Returns ``(images, caption, path)`` or None.
    """
    found = []
    for trials in trial_files:
        for path in sorted((trials.parent / "rollouts").glob("*.npz")):
            try:
                with np.load(path, allow_pickle=False) as data:
                    if "images" not in data or "meta" not in data:
                        continue
                    meta = json.loads(str(data["meta"]))
            except (OSError, ValueError, json.JSONDecodeError) as exc:
                raise DataFormatError(f"{path}: unreadable rollout ({' '.join(str(exc).split())})") from None
            if meta.get("success") in (True, 1):
                found.append((meta.get("condition") != cfg.figures.filmstrip_condition,
                              not path.parent.parent.name.startswith(f"proposed-{primary}"),
                              not path.name.startswith("table1-"), str(path), path, meta))
    if not found:
        return None
    *_, path, meta = min(found, key=lambda f: f[:4])
    with np.load(path, allow_pickle=False) as data:
        images = np.asarray(data["images"])
    if images.dtype != np.uint8 or images.ndim != 4 or images.shape[-1] != 3 or len(images) == 0:
        raise DataFormatError(f"{path}: key 'images' must be uint8 [T, H, W, 3], got {images.dtype} {list(images.shape)}")
    grasp = meta.get("grasp_time")
    caption = (f"{path.parent.parent.name}: successful grasp, {meta.get('condition')}, lane {meta.get('lane')}"
               + (f", grasped at {float(grasp):.1f} s" if isinstance(grasp, (int, float)) else ""))
    return images, caption, path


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
    lanes_y = cfg.lanes_y or None
    trials = read_trials_files(files, cfg.taught_lanes, allow_duplicates=bool(cfg.sweep_dir), lanes_y=lanes_y)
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
    ensembles = Path(cfg.ensembles_dir)  # the ensemble stage's: <name>/validation/, <name>/table1/
    validation = Path(cfg.results_dir) / "validation"  # the validate stage's: <run>/trials.csv, <run>/checkpoints.csv
    validation_files = [] if cfg.sweep_dir else (run_files(validation, "trials.csv", cfg.runs)
                                                 + sorted(ensembles.glob("*/validation/trials.csv")))
    selection = select_seeds(read_trials_files(validation_files, cfg.taught_lanes, lanes_y=lanes_y)
                             if validation_files else pd.DataFrame())
    ensemble_files = [] if cfg.sweep_dir else sorted(ensembles.glob("*/table1/trials.csv"))
    ensemble_trials = (read_trials_files(ensemble_files, cfg.taught_lanes, lanes_y=lanes_y) if ensemble_files
                       else table_trials.iloc[0:0])
    write_csv(out("tables/selection.csv"), selection)
    choices = read_checkpoint_choices([] if cfg.sweep_dir else run_files(validation, "checkpoints.csv", cfg.runs))
    write_csv(out("tables/checkpoints.csv"), choices)
    candidates = pd.concat([table_trials, ensemble_trials], ignore_index=True) if ensemble_files else table_trials
    selected = build_table1(selected_trials(candidates, selection), tc) if not selection.empty else table.iloc[0:0]
    write_csv(out("tables/table1_selected.csv"), selected)
    ensemble_table = build_table1(ensemble_trials, tc)
    write_csv(out("tables/table1_ensembles.csv"), ensemble_table)
    chosen = (checkpoint_choices_markdown(choices) + "\n" if not choices.empty else "") + selection_markdown(selection) \
        + ("\n" + table1_markdown(selected, tc, "the chosen seed or seed ensemble of each row") if not selection.empty
           else "") \
        + ("\n" + table1_markdown(ensemble_table, tc, "each row's seeds stepped together as one policy (the ensemble "
                                   "stage), whether chosen or not") if ensemble_files else "")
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

    generalisation = _generalisation(cfg, table_trials, out)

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
        notes.append("No recorded camera frames of a successful trial (<run>/rollouts/*.npz): filmstrip not drawn.")
        fig.plot_placeholder(out("figures/filmstrip.png"), "no recorded frames of a successful trial", fc)
    else:
        images, caption, _ = film
        fig.plot_filmstrip(images, caption, out("figures/filmstrip.png"), fc)

    write_json(out("metrics.json"), _metrics(table, states_table))
    choices = "" if cfg.sweep_dir or not cfg.design_file else departures_markdown(design_departures(cfg.design_file), cfg.design_file)
    md = _report_markdown(cfg, files, trials, table, per_seed, robustness, states_table, notes, pooled_ok, fidelity, chosen, choices,
                          generalisation)
    write_text(out("report.md"), md)
    return written, notes


def _generalisation(cfg: ReportConfig, trials: pd.DataFrame, out) -> str:
    """The generalisation task's tables and figures (policies beside the ceiling); returns its markdown."""
    gc = cfg.generalisation
    ceiling_file = Path(cfg.results_dir) / CEILING_DIR / "trials.csv"
    ceiling = read_trials(ceiling_file, cfg.taught_lanes, cfg.lanes_y or None) if ceiling_file.is_file() and not cfg.sweep_dir else None
    rows = gen.task_trials(trials, gc.task, cfg.lanes_y, ceiling)
    cells = gen.cell_table(rows, cfg.tables.primary_model)
    curves = gen.curve_table(rows, cfg.tables.confidence, cfg.tables.primary_model)
    write_csv(out("tables/generalisation_cells.csv"), cells)
    write_csv(out("tables/generalisation_curves.csv"), curves)
    text = gen.markdown(cells, curves, gc, cfg.taught_rpms)
    write_text(out("tables/generalisation.md"), text)
    if cells.empty:
        for rel in ("figures/generalisation_maps.png", "figures/generalisation_curves.png"):
            fig.plot_placeholder(out(rel), f"no trials of task '{gc.task}'", cfg.figures)
    else:
        gen.plot_maps(cells, cfg.taught_rpms, out("figures/generalisation_maps.png"), cfg.figures.dpi)
        gen.plot_curves(curves, cfg.taught_rpms, gc.threshold, cfg.tables.confidence,
                        out("figures/generalisation_curves.png"), cfg.figures.dpi)
    return text


def _report_markdown(cfg, files, trials, table, per_seed, robustness, states, notes, pooled_ok, fidelity, chosen, choices,
                     generalisation="") -> str:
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
              "Each run's checkpoint, chosen among its saved epochs by closed-loop success on validation trials that "
              "Table I never uses (the `validate` stage; the tables above use these checkpoints), then one seed per "
              "method and model by the same score, and its Table I trials, which no choice saw (the table above "
              "pools every seed). Where the `ensemble` stage ran, the row's seeds stepped together as one policy "
              "(arm commands averaged, the gripper closed by majority) are one more candidate, scored on the same "
              "validation trials; a tie goes to the single seed.", "",
              chosen,
              "## Imitation fidelity: the data's ceiling and the training conditions", "", fidelity,
              "## Robustness tasks (paper V-C to V-F)", "", robustness_markdown(robustness, tc),
              "## Beyond Table I: success over continuous speed and position", "",
              f"Task `{cfg.generalisation.task}`: fixed belt speeds × start positions across the belt (seeds pooled), "
              "beside the twin's ideal controller (the `ceiling` stage: ground truth, no camera). Outlined cells: a taught "
              f"lane at a taught speed ({', '.join(f'{r:g}' for r in cfg.taught_rpms)} rpm). Reading: the rpm range over which "
              f"success stays ≥ {100 * cfg.generalisation.threshold:.0f} %, at taught and at untaught positions.", "",
              generalisation,
              "![Success over belt speed and start position](figures/generalisation_maps.png)", "",
              "![Success against belt speed, taught and untaught positions](figures/generalisation_curves.png)", "",
              "## Internal representation (paper V-B, Fig. 5; V-F, Fig. 7)", "",
              "![PCA of the recurrent state](figures/pca_lstm.png)", "",
              "![PCA of the feed-forward named layer](figures/pca_ffn.png)", "",
              internal_states_markdown(states, cfg),
              "![Probe accuracy over time](figures/probe_accuracy.png)", "",
              "## Training", "", "![Training curves](figures/training_curves.png)", "",
              "## A recorded grasp", "", "![Filmstrip](figures/filmstrip.png)", ""]
    return "\n".join(parts)
