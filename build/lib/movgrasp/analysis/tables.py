"""Success-rate tables: Table I (paper section V-A) and the robustness tasks (V-C to V-F).

Every cell pools the trials of all training seeds of one policy (method + model) and
carries its trial count and a Wilson interval (:mod:`.stats`). The paper's own numbers
are kept beside ours: ``PAPER_TABLE1`` is its Table I (10 real-robot trials per cell),
``PAPER_ROBUSTNESS`` what its sections V-C to V-F report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from movgrasp.analysis.stats import wilson_interval
from movgrasp.vocabulary import CONDITIONS, FAILURE_LABELS, TASKS

TABLE1_COLUMNS: tuple[str, ...] = (
    "row", "method", "model", "positions", "condition", "successes", "trials",
    "success_rate", "ci_low", "ci_high", "paper_success_rate",
)
#: Sections V-C to V-F; ``generalisation`` (beyond the paper) has its own section (:mod:`movgrasp.analysis.generalisation`).
ROBUSTNESS_TASKS: tuple[str, ...] = tuple(t for t in TASKS if t not in ("table1", "generalisation"))

#: Paper Table I, success rate (0-1) per (method, positions) and condition. The paper
#: ran only the LSTM, so these cells belong to the ``primary_model`` rows (a)-(d).
PAPER_TABLE1: dict[tuple[str, str], dict[str, float]] = {
    ("conventional", "taught"): {c: (0.8 if c == "step-100-50" else 1.0) for c in CONDITIONS},
    ("conventional", "untaught"): {c: 0.0 for c in CONDITIONS},
    ("proposed", "taught"): {c: 1.0 for c in CONDITIONS},
    ("proposed", "untaught"): {c: 1.0 for c in CONDITIONS},
}
#: Row letters and labels of the paper's Table I.
PAPER_ROWS: tuple[tuple[str, str, str, str], ...] = (
    ("a", "conventional", "taught", "Conventional w/ taught position"),
    ("b", "conventional", "untaught", "Conventional w/ untaught position"),
    ("c", "proposed", "taught", "Proposed w/ taught position"),
    ("d", "proposed", "untaught", "Proposed w/ untaught position"),
)
#: What sections V-C to V-F report, per (task, method): (success rate or None, note).
#: ``object_contains`` entries refine untaught-objects per object name (section V-D).
PAPER_ROBUSTNESS: dict[tuple[str, str], tuple[float | None, str]] = {
    ("disturbance", "proposed"): (None, "grasped after the object was moved (V-C; video, no count)"),
    ("rolling-ball", "proposed"): (5 / 6, "5 of 6 (V-E)"),
    ("rolling-ball", "conventional"): (0.0, "not once (V-E)"),
    ("irregular", "proposed"): (None, "reached but did not grasp the apple (V-F, no count)"),
}
PAPER_UNTAUGHT_OBJECTS: tuple[tuple[str, float | None, str], ...] = (
    ("blue", None, "no reach: hue differs from the taught red (V-D)"),
    ("silver", None, "no reach: hue differs from the taught red (V-D)"),
    ("", None, "grasped at 88 rpm (V-D; no count)"),
)


@dataclass
class TableConfig:
    """How the tables are built (``report.tables`` in ``conf/report/default.yaml``)."""

    conditions: list[str] = field(default_factory=lambda: list(CONDITIONS))  # Table I columns, in order
    primary_model: str = "lstm"      # the paper's model: its proposed/conventional runs are rows (a)-(d)
    confidence: float = 0.95         # Wilson interval level
    table1_task: str = "table1"      # the trials' task value that feeds Table I
    robustness_tasks: list[str] = field(default_factory=lambda: list(ROBUSTNESS_TASKS))


def _rate(successes: int, trials: int, confidence: float) -> tuple[float, float, float]:
    if trials == 0:
        return (math.nan, math.nan, math.nan)
    low, high = wilson_interval(int(successes), int(trials), confidence)
    return (successes / trials, low, high)


def policy_rows(trials: pd.DataFrame, cfg: TableConfig) -> list[tuple[str, str, str, str, str]]:
    """Rows of Table I present in ``trials``: (row, method, model, positions, label).

    The paper's rows keep their letters (a)-(d) for the ``primary_model``; every other
    policy follows as (e), (f), ... with proposed before conventional, then by model.
    """
    table = trials[trials["task"] == cfg.table1_task]
    present = set(zip(table["method"], table["model"], table["positions"]))
    rows = []
    for letter, method, positions, label in PAPER_ROWS:
        if (method, cfg.primary_model, positions) in present:
            rows.append((letter, method, cfg.primary_model, positions, f"{label} ({cfg.primary_model})"))
    others = sorted(
        {(m, mo) for m, mo, _ in present if not (mo == cfg.primary_model and m in ("proposed", "conventional"))},
        key=lambda k: (k[0] != "proposed", k[0] != "conventional", k[0], k[1]),
    )
    letter_code = ord("e")
    for method, model in others:
        for positions in ("taught", "untaught"):
            if (method, model, positions) in present:
                label = f"{method.capitalize()} w/ {positions} position ({model})"
                rows.append((_letter(letter_code), method, model, positions, label))
                letter_code += 1
    return rows


def _letter(code: int) -> str:
    index = code - ord("a")
    text = ""
    while True:
        text = chr(ord("a") + index % 26) + text
        index = index // 26 - 1
        if index < 0:
            return text


def build_table1(trials: pd.DataFrame, cfg: TableConfig) -> pd.DataFrame:
    """Table I in long form: one line per (row, condition), columns ``TABLE1_COLUMNS``.

    Seeds of one policy are pooled. Cells without trials have ``trials = 0`` and empty
    rates; ``paper_success_rate`` is empty where the paper has no cell.
    """
    table = trials[trials["task"] == cfg.table1_task]
    counts = table.groupby(["method", "model", "positions", "condition"])["success"].agg(["sum", "count"])
    lines = []
    for letter, method, model, positions, _label in policy_rows(trials, cfg):
        paper = PAPER_TABLE1.get((method, positions), {}) if model == cfg.primary_model else {}
        for condition in cfg.conditions:
            key = (method, model, positions, condition)
            successes, n = (int(counts.loc[key, "sum"]), int(counts.loc[key, "count"])) if key in counts.index else (0, 0)
            rate, low, high = _rate(successes, n, cfg.confidence)
            lines.append({
                "row": letter, "method": method, "model": model, "positions": positions,
                "condition": condition, "successes": successes, "trials": n,
                "success_rate": rate, "ci_low": low, "ci_high": high,
                "paper_success_rate": paper.get(condition, math.nan),
            })
    return pd.DataFrame(lines, columns=list(TABLE1_COLUMNS))


def _pct(value: float) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{100 * value:.0f}"


def _cell(line: pd.Series) -> str:
    if line["trials"] == 0:
        return "–"
    return f"{_pct(line['success_rate'])} [{_pct(line['ci_low'])}–{_pct(line['ci_high'])}]"


def _header_labels(conditions: list[str]) -> list[str]:
    labels = []
    for c in conditions:
        if c.startswith("fixed-"):
            labels.append(c.split("-", 1)[1])
        elif c.startswith("step-"):
            a, b = c.split("-")[1:3]
            labels.append(f"{a} to {b}")
        else:
            labels.append(c.capitalize())
    return labels


def _row_labels(table: pd.DataFrame, cfg: TableConfig) -> dict[str, str]:
    labels = {}
    for letter, method, positions, label in PAPER_ROWS:
        labels[(letter, method, cfg.primary_model, positions)] = f"{label} ({cfg.primary_model})"
    out = {}
    for (letter, method, model, positions), _ in table.groupby(["row", "method", "model", "positions"], sort=False):
        out[letter] = labels.get((letter, method, model, positions),
                                 f"{method.capitalize()} w/ {positions} position ({model})")
    return out


def _trial_note(table: pd.DataFrame) -> str:
    measured = table[table["trials"] > 0]["trials"]
    if measured.empty:
        return "no trials"
    if measured.nunique() == 1:
        return f"{int(measured.iloc[0])} trials per cell"
    return f"{int(measured.min())}–{int(measured.max())} trials per cell"


def table1_markdown(table: pd.DataFrame, cfg: TableConfig, scope: str = "pooled over seeds") -> str:
    """Table I as Markdown, laid out like the paper's (rows (a)-(d)..., 5 fixed + 3 variable speeds).

    Each measured cell is ``rate [ci_low–ci_high]`` in percent; the paper's rows follow.
    ``scope`` says whose trials the rows hold.
    """
    heads = _header_labels(cfg.conditions)
    level = f"{100 * cfg.confidence:.0f} %"
    out = [
        f"**Table I. Success rate of the speed-change task [%]** — ours: {scope}, "
        f"Wilson {level} interval in brackets, {_trial_note(table)}; paper: 10 trials per cell.",
        "",
        "| | " + " | ".join(heads) + " |",
        "|---|" + "---:|" * len(heads),
    ]
    labels = _row_labels(table, cfg)
    for letter, rows in table.groupby("row", sort=False):
        by_condition = {r["condition"]: r for _, r in rows.iterrows()}
        cells = [_cell(by_condition[c]) if c in by_condition else "–" for c in cfg.conditions]
        out.append(f"| ({letter}) {labels[letter]} | " + " | ".join(cells) + " |")
    for letter, method, positions, label in PAPER_ROWS:
        paper = PAPER_TABLE1[(method, positions)]
        cells = [_pct(paper.get(c, math.nan)) for c in cfg.conditions]
        out.append(f"| *paper ({letter}) {label}* | " + " | ".join(f"*{c}*" for c in cells) + " |")
    groups = [c for c in cfg.conditions]
    fixed = sum(1 for c in groups if c.startswith("fixed-"))
    out += ["", f"Columns: {fixed} fixed belt speeds [rpm] (68 and 88 untaught), then speed changes [rpm]. "
                "Taught positions: lanes A, C, E; untaught: B, D (the paper tested C and B).", ""]
    return "\n".join(out)


def table1_latex(table: pd.DataFrame, cfg: TableConfig) -> str:
    """Table I as a LaTeX ``table*`` with the paper's ``l||ccccc||ccc`` layout, paper rows below ours."""
    heads = _header_labels(cfg.conditions)
    fixed = sum(1 for c in cfg.conditions if c.startswith("fixed-"))
    variable = len(cfg.conditions) - fixed
    spec = "l||" + "c" * fixed + ("||" + "c" * variable if variable else "")
    level = f"{100 * cfg.confidence:.0f}\\,\\%"

    def cell(line) -> str:
        if line["trials"] == 0:
            return "--"
        return f"{_pct(line['success_rate'])}\\,{{\\scriptsize[{_pct(line['ci_low'])},{_pct(line['ci_high'])}]}}"

    lines = [
        "\\begin{table*}[p]",
        "\\begin{center}",
        f"\\caption{{Success rate of speed change task [\\%]: ours ({_trial_note(table)}, pooled over seeds; "
        f"Wilson {level} interval in brackets) and the paper's (10 trials per cell)}}",
        f"    \\begin{{tabular}}{{{spec}}} \\hline",
        "    & \\multicolumn{" + str(fixed) + "}{c" + ("||" if variable else "") + "}{Fixed Speed [rpm]}"
        + (f" & \\multicolumn{{{variable}}}{{c}}{{Variable Speed [rpm]}}" if variable else "") + " \\\\",
        "    & " + " & ".join(heads) + " \\\\ \\hline \\hline",
    ]
    labels = _row_labels(table, cfg)
    for letter, rows in table.groupby("row", sort=False):
        by_condition = {r["condition"]: r for _, r in rows.iterrows()}
        cells = [cell(by_condition[c]) if c in by_condition else "--" for c in cfg.conditions]
        lines.append(f"    ({letter}) {labels[letter]} & " + " & ".join(cells) + " \\\\")
    lines.append("    \\hline")
    for letter, method, positions, label in PAPER_ROWS:
        paper = PAPER_TABLE1[(method, positions)]
        lines.append(f"    Paper ({letter}) {label} & " + " & ".join(_pct(paper.get(c, math.nan)) for c in cfg.conditions) + " \\\\")
    lines += ["    \\hline", "  \\end{tabular}", " \\label{tab:results1}", "\\end{center}", "\\end{table*}", ""]
    return "\n".join(lines).replace("–", "--")


PER_SEED_COLUMNS: tuple[str, ...] = (
    "method", "model", "seed", "positions", "worst_condition", "successes", "trials",
    "success_rate", "ci_low", "ci_high", "mean_success_rate", "conditions",
)


def build_table1_per_seed(trials: pd.DataFrame, cfg: TableConfig) -> pd.DataFrame:
    """For each training seed of each policy and positions, its worst Table I cell.

    Pooling hides a seed that fails; this table shows, per seed, the condition with the
    lowest success rate (first in column order on ties), its interval, and the mean rate
    over the measured conditions.
    """
    table = trials[(trials["task"] == cfg.table1_task) & trials["condition"].isin(cfg.conditions)]
    order = {c: i for i, c in enumerate(cfg.conditions)}
    lines = []
    for (method, model, seed, positions), group in table.groupby(["method", "model", "seed", "positions"]):
        cells = group.groupby("condition")["success"].agg(["sum", "count"])
        cells["rate"] = cells["sum"] / cells["count"]
        cells["order"] = [order[c] for c in cells.index]
        worst = cells.sort_values(["rate", "order"]).iloc[0]
        rate, low, high = _rate(int(worst["sum"]), int(worst["count"]), cfg.confidence)
        lines.append({
            "method": method, "model": model, "seed": int(seed), "positions": positions,
            "worst_condition": worst.name, "successes": int(worst["sum"]), "trials": int(worst["count"]),
            "success_rate": rate, "ci_low": low, "ci_high": high,
            "mean_success_rate": float(cells["rate"].mean()), "conditions": int(len(cells)),
        })
    frame = pd.DataFrame(lines, columns=list(PER_SEED_COLUMNS))
    return _sort_policies(frame, cfg, extra=["seed", "positions"])


def _sort_policies(frame: pd.DataFrame, cfg: TableConfig, extra: list[str]) -> pd.DataFrame:
    if frame.empty:
        return frame
    key = frame.apply(lambda r: (r["model"] != cfg.primary_model, r["method"] != "conventional",
                                 r["method"], r["model"]), axis=1)
    frame = frame.assign(_key=key).sort_values(["_key"] + extra, kind="stable").drop(columns="_key")
    return frame.reset_index(drop=True)


def per_seed_markdown(frame: pd.DataFrame) -> str:
    out = ["**Worst Table I cell per training seed** (rate [Wilson interval] in %, mean over conditions).", "",
           "| method | model | seed | positions | worst condition | worst cell | mean |",
           "|---|---|---:|---|---|---:|---:|"]
    for _, r in frame.iterrows():
        out.append(f"| {r['method']} | {r['model']} | {r['seed']} | {r['positions']} | {r['worst_condition']} | "
                   f"{_pct(r['success_rate'])} [{_pct(r['ci_low'])}–{_pct(r['ci_high'])}] ({r['successes']}/{r['trials']}) | "
                   f"{_pct(r['mean_success_rate'])} |")
    if frame.empty:
        out.append("| – | – | – | – | – | – | – |")
    return "\n".join(out) + "\n"


ROBUSTNESS_COLUMNS: tuple[str, ...] = (
    "task", "method", "model", "object", "successes", "trials", "success_rate", "ci_low", "ci_high",
    *[f"share_{label}" for label in FAILURE_LABELS], "share_unlabelled", "paper_success_rate", "paper_note",
)


def _paper_robustness(task: str, method: str, model: str, obj: str, cfg: TableConfig) -> tuple[float, str]:
    if model != cfg.primary_model:
        return (math.nan, "")
    if task == "untaught-objects":
        if method != "proposed":
            return (math.nan, "")
        for needle, rate, note in PAPER_UNTAUGHT_OBJECTS:
            if needle in obj:
                return (math.nan if rate is None else rate, note)
    rate, note = PAPER_ROBUSTNESS.get((task, method), (None, ""))
    return (math.nan if rate is None else rate, note)


def build_robustness(trials: pd.DataFrame, cfg: TableConfig) -> pd.DataFrame:
    """One line per (task, policy, object) for the robustness tasks (sections V-C to V-F).

    ``share_<label>`` is the fraction of *all* trials of that line that failed with the
    label (so the shares and the success rate add up to 1); ``share_unlabelled`` counts
    failures without a label.
    """
    table = trials[trials["task"].isin(cfg.robustness_tasks)]
    lines = []
    for (task, method, model, obj), group in table.groupby(["task", "method", "model", "object"]):
        n = len(group)
        successes = int(group["success"].sum())
        rate, low, high = _rate(successes, n, cfg.confidence)
        failed = group[group["success"] == 0]["failure"]
        shares = {f"share_{label}": float((failed == label).sum() / n) for label in FAILURE_LABELS}
        paper_rate, note = _paper_robustness(task, method, model, obj, cfg)
        lines.append({"task": task, "method": method, "model": model, "object": obj, "successes": successes,
                      "trials": n, "success_rate": rate, "ci_low": low, "ci_high": high, **shares,
                      "share_unlabelled": float((failed == "").sum() / n),
                      "paper_success_rate": paper_rate, "paper_note": note})
    frame = pd.DataFrame(lines, columns=list(ROBUSTNESS_COLUMNS))
    if frame.empty:
        return frame
    task_order = {t: i for i, t in enumerate(cfg.robustness_tasks)}
    frame = frame.assign(_t=frame["task"].map(task_order))
    frame = _sort_policies(frame, cfg, extra=["object"]).sort_values("_t", kind="stable").drop(columns="_t")
    return frame.reset_index(drop=True)


def robustness_markdown(frame: pd.DataFrame, cfg: TableConfig) -> str:
    """The robustness tables as Markdown, one section per task."""
    level = f"{100 * cfg.confidence:.0f} %"
    labels = list(FAILURE_LABELS) + ["unlabelled"]
    out = [f"**Robustness tasks** (sections V-C to V-F): success rate [Wilson {level} interval] and the share of "
           "all trials that failed with each label, in %.", ""]
    for task in cfg.robustness_tasks:
        rows = frame[frame["task"] == task]
        out += [f"### {task}", ""]
        if rows.empty:
            out += ["No trials of this task were evaluated.", ""]
            continue
        out.append("| method | model | object | n | success | " + " | ".join(labels) + " | paper |")
        out.append("|---|---|---|---:|---:|" + "---:|" * len(labels) + "---|")
        for _, r in rows.iterrows():
            paper = r["paper_note"] or ""
            if not math.isnan(r["paper_success_rate"]):
                paper = f"{_pct(r['paper_success_rate'])} % — {paper}" if paper else f"{_pct(r['paper_success_rate'])} %"
            shares = " | ".join(_pct(r[f"share_{label}"]) for label in labels)
            out.append(f"| {r['method']} | {r['model']} | {r['object']} | {r['trials']} | "
                       f"{_pct(r['success_rate'])} [{_pct(r['ci_low'])}–{_pct(r['ci_high'])}] | {shares} | {paper} |")
        out.append("")
    return "\n".join(out)


def success_grid(trials: pd.DataFrame, cfg: TableConfig, lanes: list[str]) -> dict[tuple[str, str], np.ndarray]:
    """Per policy (method, model): success rate [lane, condition] of Table I trials (NaN where none)."""
    table = trials[trials["task"] == cfg.table1_task]
    grids = {}
    for (method, model), group in table.groupby(["method", "model"]):
        rates = group.groupby(["lane", "condition"])["success"].mean()
        grid = np.full((len(lanes), len(cfg.conditions)), np.nan)
        for i, lane in enumerate(lanes):
            for j, condition in enumerate(cfg.conditions):
                if (lane, condition) in rates.index:
                    grid[i, j] = rates.loc[(lane, condition)]
        grids[(method, model)] = grid
    return grids
