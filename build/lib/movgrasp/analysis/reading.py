"""The report's reading: the prose that states what Table I, the robustness table and the internal states show."""

from __future__ import annotations

import math

import pandas as pd

from movgrasp.analysis.report_config import ReportConfig
from movgrasp.analysis.tables import PAPER_ROWS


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

    # The paper's Fig. 5 compares the two methods' recurrent states: Table I's model when it is
    # recurrent, else the first recurrent model trained with both methods.
    order = cfg.pca.recurrent_kinds
    recurrent = sorted({(order.index(k[2]), k[1]) for k in means.index if k[2] in order})
    both = [m for _, m in recurrent if {("proposed", m), ("conventional", m)} <= {k[:2] for k in means.index}]
    fig5 = primary if primary in both else next(iter(both), None)
    key_p = next((k for k in means.index if k[0] == "proposed" and k[1] == fig5), None)
    key_c = next((k for k in means.index if k[0] == "conventional" and k[1] == fig5), None)
    if key_p and key_c:
        p, c = means.loc[key_p], means.loc[key_c]
        lines.append(
            f"Internal states ({fig5}, mean over seeds): speed is decoded across lanes with accuracy "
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
