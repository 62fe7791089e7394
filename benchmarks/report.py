"""Speed targets and the two output files (``reports/benchmarks.json`` and ``.md``).

Every target is checked against the median of its measure; a target whose measure was
not taken at the size it names (``--quick`` shrinks the grid and the training) is shown
as not applicable rather than met or missed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from movgrasp.io import write_json, write_text

#: Table I grid size and paper training length the eval and train targets refer to.
GRID_EPISODES = 800
PAPER_EPOCHS = 600


@dataclass(frozen=True)
class Target:
    key: str  # the measure, as listed in the markdown
    limit: float
    unit: str
    value: Callable[[dict], float | None]  # the measured value (median) from the results
    applies: Callable[[dict], bool] = lambda r: True


def _median(key: str) -> Callable[[dict], float | None]:
    return lambda r: (r.get(key) or {}).get("median")


TARGETS: tuple[Target, ...] = (
    Target("episode_s", 0.5, "s", _median("episode_s")),
    Target("episode_over_floor", 1.3, "x", lambda r: r.get("episode_over_floor")),
    Target("policy_step_ms_p50 (lstm)", 1.0, "ms", lambda r: (r.get("policy_step_ms_p50") or {}).get("lstm")),
    Target("policy_step_ms_p99 (lstm)", 3.0, "ms", lambda r: (r.get("policy_step_ms_p99") or {}).get("lstm")),
    Target("eval_grid_s", 150.0, "s", _median("eval_grid_s"),
           lambda r: (r.get("eval_grid_s") or {}).get("episodes") == GRID_EPISODES),
    Target("train_total_s", 120.0, "s", _median("train_total_s"),
           lambda r: (r.get("train_total_s") or {}).get("epochs") == PAPER_EPOCHS),
    Target("repro_noop_s", 10.0, "s", _median("repro_noop_s")),
    Target("bench_total_s", 600.0, "s", lambda r: r.get("bench_total_s"), lambda r: not r.get("settings", {}).get("quick")),
)


def check_targets(results: dict[str, Any]) -> dict[str, Any]:
    """``{measure: {"limit", "unit", "value", "met"}}``; ``met`` is None when not applicable or not measured."""
    out = {}
    for t in TARGETS:
        value = t.value(results)
        met = None if value is None or not t.applies(results) else bool(value <= t.limit)
        out[t.key] = {"limit": t.limit, "unit": t.unit, "value": value, "met": met}
    return out


def _fmt(value: Any, unit: str = "") -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        text = f"{value:.3g}" if abs(value) < 100 else f"{value:.0f}"
    else:
        text = str(value)
    return f"{text} {unit}".strip()


def _mark(target: dict[str, Any] | None) -> str:
    if target is None:
        return ""
    limit = f"≤ {_fmt(target['limit'], target['unit'])}"
    if target["met"] is None:
        return f"{limit} (n/a)"
    return f"{limit} {'✓' if target['met'] else '✗'}"


def _yes(value: bool | None) -> str:
    return "—" if value is None else ("yes" if value else "**no**")


def _stat_row(name: str, stat: dict[str, Any] | None, unit: str, target: dict | None, note: str = "") -> str:
    if not stat:
        return f"| `{name}` | — | — | — | {_mark(target)} | not measured |"
    if "skipped" in stat:
        return f"| `{name}` | — | — | — | {_mark(target)} | skipped: {stat['skipped']} |"
    spread = f"{_fmt(stat['p10'])}–{_fmt(stat['p90'])}"
    return f"| `{name}` | {_fmt(stat['median'], unit)} | {spread} | {stat['n']} | {_mark(target)} | {note} |"


def render_markdown(results: dict[str, Any]) -> str:
    """The human-readable table of ``results`` (the JSON document)."""
    m, s, t = results["machine"], results["settings"], results["targets"]
    lines = [
        "# Benchmarks",
        "",
        f"Written by `python -m benchmarks{' --quick' if s.get('quick') else ''}` (`make bench`); "
        "every value is the median of repeated runs, with the 10th–90th percentile spread. "
        "`docs/benchmarks.md` says what each measure covers.",
        "",
        "## Machine",
        "",
        f"- CPU: {m['cpu']} ({m.get('cpu_capability') or 'capability not recorded'} kernels) — {m['cores']} cores ({m['cores_usable']} usable), {m['ram_gib']} GiB RAM",
        f"- Python {m['python']}, torch {m['torch']}, mujoco {m['mujoco']}, pytorch-lightning "
        f"{m['pytorch_lightning']}, numpy {m['numpy']}, dvc {m['dvc']}; MUJOCO_GL={m['mujoco_gl']}",
        f"- Load average at start (1, 5, 15 min): {m['load_average_start']}; at the end: {m.get('load_average_end')}",
        f"- Mode: {'quick (shrunk: not comparable with the targets marked n/a)' if s.get('quick') else 'full'}; "
        f"total {_fmt(results.get('bench_total_s'), 's')}",
        "",
        "## Results",
        "",
        "| measure | median | p10–p90 | n | target | note |",
        "|---|---|---|---|---|---|",
    ]
    policy = results.get("policy_step_ms") or {}
    row = lines.append
    row(_stat_row("render_ms", results.get("render_ms"), "ms", None, "one 64×128 frame"))
    row(_stat_row("physics_episode_s", results.get("physics_episode_s"), "s", None,
                  f"{s.get('episode_steps')} steps of physics alone"))
    row(_stat_row("episode_s", results.get("episode_s"), "s", t.get("episode_s"),
                  f"closed loop, lstm ({s.get('lstm_weights')}), 1 thread"))
    floor, ratio = results.get("episode_floor_s"), results.get("episode_over_floor")
    row(f"| `episode_floor_s` | {_fmt(floor, 's')} | — | — | | physics + frames + policy steps |")
    row(f"| `episode_over_floor` | {_fmt(ratio, '×')} | — | — | {_mark(t.get('episode_over_floor'))} | episode_s / floor |")
    for kind, stat in policy.items():
        extra = {"lstm": ("policy_step_ms_p50 (lstm)", "policy_step_ms_p99 (lstm)")}.get(kind)
        p50, p99 = stat["median"], stat["p99"]
        marks = f"p50 {_mark(t.get(extra[0]))}, p99 {_mark(t.get(extra[1]))}" if extra else ""
        row(f"| `policy_step_ms` {kind} | p50 {_fmt(p50, 'ms')} | p99 {_fmt(p99, 'ms')} | {stat['n']} | {marks} | "
            f"{stat['params']} params, {stat['weights']}; CPU time p50 {_fmt(stat.get('cpu_p50'), 'ms')}, "
            f"p99 {_fmt(stat.get('cpu_p99'), 'ms')} |")
    tr = results.get("transformer_step_ms")
    if tr:
        row(f"| `transformer_step_ms` | p50 {_fmt(tr['median'], 'ms')} | p99 {_fmt(tr['p99'], 'ms')} | {tr['n']} | | "
            f"{tr['params']} params (lstm {results.get('lstm_params')}); step 1 {_fmt(tr['first_step_ms'], 'ms')}, "
            f"step {tr['steps']} {_fmt(tr['last_step_ms'], 'ms')} |")
    aug = results.get("augment_s")
    row(_stat_row("augment_s", aug, "s", None,
                  f"{aug.get('sources')} → {aug.get('sequences')} sequences" if aug else ""))
    ep = results.get("train_epoch_s")
    row(_stat_row("train_epoch_s", ep, "s", None,
                  f"full batch {ep.get('sequences')}×{ep.get('steps')}, + validation" if ep else ""))
    tt = results.get("train_total_s")
    row(_stat_row("train_total_s", tt, "s", t.get("train_total_s"), f"{tt.get('epochs')} epochs" if tt else ""))
    ev = results.get("eval_grid_s")
    row(_stat_row("eval_grid_s", ev, "s", t.get("eval_grid_s"),
                  f"{ev.get('episodes')} episodes, {ev.get('workers')} workers, batch {ev.get('batch_size')}" if ev else ""))
    ls = results.get("lockstep")
    if ls:
        row(f"| `lockstep_speedup` | {_fmt(ls['speedup'], '×')} | — | {ls['lockstep']['n']} | | {ls['trials']} trials × {ls['steps']} steps: "
            f"one at a time {_fmt(ls['one_at_a_time_s'], 's')}, lock-step {_fmt(ls['lockstep_s'], 's')}; "
            f"same successes {_yes(ls.get('same_successes'))}, same commands bit for bit {_yes(ls.get('same_commands'))} |")
    row(_stat_row("repro_noop_s", results.get("repro_noop_s"), "s", t.get("repro_noop_s"), "second `dvc repro`"))
    row(f"| `bench_total_s` | {_fmt(results.get('bench_total_s'), 's')} | — | 1 | {_mark(t.get('bench_total_s'))} | whole run |")
    lines += ["", "## Inputs", ""]
    for key in ("source_logs", "training_data", "lstm_policy", "eval_policy"):
        if key in s:
            lines.append(f"- {key.replace('_', ' ')}: {s[key]}")
    lines.append("")
    return "\n".join(lines)


def write_outputs(results: dict[str, Any], out_dir: Path) -> tuple[Path, Path]:
    """Write ``benchmarks.json`` and ``benchmarks.md`` into ``out_dir`` atomically."""
    results["targets"] = check_targets(results)
    json_path, md_path = Path(out_dir) / "benchmarks.json", Path(out_dir) / "benchmarks.md"
    write_json(json_path, results)
    write_text(md_path, render_markdown(results))
    return json_path, md_path


__all__ = ["GRID_EPISODES", "PAPER_EPOCHS", "TARGETS", "Target", "check_targets", "render_markdown", "write_outputs"]
