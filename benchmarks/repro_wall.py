"""The wall time of a full paper ``dvc repro``: ``python -m benchmarks.repro_wall`` (``make bench-repro``).

Clones the repository's HEAD into a fresh folder, runs ``python -m movgrasp.parallel_repro``
there (every stage, every core unless ``--jobs``), and writes ``<out>/benchmarks_repro.json``
and ``.md``: the wall time beside its goal, each stage's time, the time per stage kind, and
how much of the cores the repro kept busy. The clone is kept (``--clone``), so its
``dvc.lock``, ``reports/`` and models can be inspected or copied back.

``--from-log LOG`` reads those figures from the log of a ``parallel_repro`` run that has
already finished (its ``[  t s] done <stage> (d s)`` lines and the closing summary) instead
of running one::

    python -m benchmarks.repro_wall --clone /tmp/repro --jobs 2      # about 2.5 h on 2 cores
    python -m benchmarks.repro_wall --from-log /tmp/repro.log --jobs 2
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from benchmarks import fresh_clone, head_commit, machine_info
from movgrasp.io import write_json, write_text

#: The goal for the full paper repro on this machine kind (2 cores, no GPU) [s].
REPRO_GOAL_S = 36 * 60.0

_DONE = re.compile(r"^\[\s*([0-9.]+) s\] done\s+(\S+)\s+\(([0-9.]+) s(, up to date)?\)")
_SUMMARY = re.compile(r"^(\d+) stages run, (\d+) up to date, (\d+) lock retries, ([0-9.]+) s$")


def parse_log(text: str) -> dict[str, Any]:
    """Per-stage seconds and the totals of one ``parallel_repro`` log; ValueError if it did not finish."""
    stages: dict[str, float] = {}
    summary = None
    for line in text.splitlines():
        if m := _DONE.match(line):
            if not m.group(4):  # stages found up to date cost nothing worth counting
                stages[m.group(2)] = float(m.group(3))
        elif m := _SUMMARY.match(line.strip()):
            summary = m
    if summary is None:
        raise ValueError("no closing summary line ('N stages run, ... s'): the repro did not finish")
    return {
        "wall_s": float(summary.group(4)),
        "stages_run": int(summary.group(1)),
        "stages_up_to_date": int(summary.group(2)),
        "lock_retries": int(summary.group(3)),
        "stage_s": stages,
    }


def summarize_repro(parsed: dict[str, Any], jobs: int) -> dict[str, Any]:
    """Add the time per stage kind (``train@...`` -> ``train``) and the cores' use to a parsed log."""
    kinds: dict[str, float] = defaultdict(float)
    for stage, seconds in parsed["stage_s"].items():
        kinds[stage.split("@")[0]] += seconds
    busy = sum(parsed["stage_s"].values())
    wall = parsed["wall_s"]
    return {
        **parsed,
        "jobs": jobs,
        "stage_kind_s": dict(sorted(kinds.items(), key=lambda kv: -kv[1])),
        "stage_sum_s": round(busy, 1),
        # Of the job slots' time, the share a stage was running in (1.0: every slot busy throughout).
        "slot_use": round(busy / (wall * jobs), 3) if wall > 0 and jobs > 0 else None,
        "goal_s": REPRO_GOAL_S,
        "met": wall <= REPRO_GOAL_S,
    }


def render_markdown(result: dict[str, Any]) -> str:
    m = result["machine"]
    minutes = result["wall_s"] / 60.0
    lines = [
        "# Benchmark: the full paper repro",
        "",
        f"Written by `python -m benchmarks.repro_wall` (`make bench-repro`) from {result['source']}.",
        "",
        f"- Machine: {m['cpu']} ({m.get('cpu_capability') or 'capability not recorded'} kernels), {m['cores']} cores ({m['cores_usable']} usable), {m['ram_gib']} GiB RAM; "
        f"torch {m['torch']}, dvc {m['dvc']}; load average when written {m['load_average_start']}",
        f"- Commit: {result.get('commit') or 'unknown'}; `--jobs {result['jobs']}`"
        + (f"; {result['note']}" if result.get("note") else ""),
        f"- **Wall time: {minutes:.1f} min** (goal ≤ {result['goal_s'] / 60:.0f} min "
        f"{'✓' if result['met'] else '✗'}); {result['stages_run']} stages run, "
        f"{result['stages_up_to_date']} up to date, {result['lock_retries']} lock retries",
        f"- Stage time summed: {result['stage_sum_s'] / 60:.1f} min; the job slots were busy "
        f"{100 * (result['slot_use'] or 0):.0f} % of the wall time",
        "",
        "| stage kind | stages | minutes | share |",
        "|---|---:|---:|---:|",
    ]
    counts: dict[str, int] = defaultdict(int)
    for stage in result["stage_s"]:
        counts[stage.split("@")[0]] += 1
    total = result["stage_sum_s"] or 1.0
    for kind, seconds in result["stage_kind_s"].items():
        lines.append(f"| {kind} | {counts[kind]} | {seconds / 60:.1f} | {100 * seconds / total:.0f} % |")
    lines += ["", "| stage | seconds |", "|---|---:|"]
    lines += [f"| `{stage}` | {seconds:.0f} |" for stage, seconds in result["stage_s"].items()]
    lines.append("")
    return "\n".join(lines)


def run_repro(repo: Path, clone: Path, jobs: int) -> tuple[str, str | None]:
    """Clone ``repo``'s HEAD into ``clone`` (which must not exist) and run the full repro there; its log."""
    env = fresh_clone(repo, clone, "--clone")
    log_path = clone / "repro.log"
    with open(log_path, "w") as log:
        code = subprocess.run([sys.executable, "-m", "movgrasp.parallel_repro", "--jobs", str(jobs)], cwd=clone,
                              env=env, stdout=log, stderr=subprocess.STDOUT).returncode
    if code != 0:
        raise SystemExit(f"the repro in {clone} failed (exit {code}); see {log_path}")
    return log_path.read_text(), head_commit(clone)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.repro_wall", description=__doc__.splitlines()[0])
    ap.add_argument("--repo", type=Path, default=Path("."), help="the repository whose HEAD is cloned")
    ap.add_argument("--clone", type=Path, help="where to clone and run (must not exist; default: a new temporary folder)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="stages at once (default: every core)")
    ap.add_argument("--from-log", type=Path, help="a finished parallel_repro log: its figures, no new run")
    ap.add_argument("--commit", help="with --from-log: the commit the logged repro ran")
    ap.add_argument("--note", default="", help="conditions worth recording (for example other work beside the run)")
    ap.add_argument("--out", type=Path, default=Path("reports"), help="folder for benchmarks_repro.json and .md")
    args = ap.parse_args(argv)
    if args.jobs < 1:
        raise SystemExit(f"--jobs {args.jobs}: must be >= 1")
    if args.from_log is not None:
        if not args.from_log.is_file():
            raise SystemExit(f"--from-log {args.from_log}: not a file")
        text, commit, source = args.from_log.read_text(), args.commit, f"the log {args.from_log}"
    else:
        import tempfile

        clone = args.clone or Path(tempfile.mkdtemp(prefix="movgrasp-repro-")) / "repo"
        started = time.strftime("%Y-%m-%d %H:%M")
        text, commit = run_repro(args.repo.resolve(), clone.resolve(), args.jobs)
        source = f"a fresh clone run at {started} ({clone})"
    try:
        parsed = parse_log(text)
    except ValueError as exc:
        raise SystemExit(f"{args.from_log or 'the repro log'}: {exc}") from None
    result = {**summarize_repro(parsed, args.jobs), "machine": machine_info(), "commit": commit, "source": source,
              "note": args.note}
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "benchmarks_repro.json", result)
    write_text(args.out / "benchmarks_repro.md", render_markdown(result))
    print(f"repro: {result['wall_s'] / 60:.1f} min (goal {REPRO_GOAL_S / 60:.0f} min); wrote {args.out}/benchmarks_repro.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
