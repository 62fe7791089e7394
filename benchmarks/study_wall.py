"""The wall time of one design-study configuration: ``python -m benchmarks.study_wall`` (``make bench-study``).

A design study trains a configuration over seeds and judges each run in closed loop
(``python -m movgrasp.ablate -m experiment=ablation seed=0,1,2 ...``: train, validate, Table I
at 10 trials per cell). This benchmark clones the repository's HEAD into a fresh folder, builds
the training data there (``dvc repro augment``, timed apart: a study reuses it), runs that sweep
with ``--jobs`` jobs at once (default: every core) and writes ``<out>/benchmarks_study.json`` and
``.md``: the sweep's wall time beside its goal, each job's training, validation and evaluation
time, and how much of the job slots the sweep kept busy.

``--from-sweep DIR`` reads the figures of a sweep that has already finished instead: every job
of ``movgrasp.ablate`` records its own times (``<job>/results/ablate.json``). For a sweep of
several configurations the per-configuration figure is its wall time x seeds / jobs, the
throughput the sweep achieved::

    python -m benchmarks.study_wall --clone /tmp/study --jobs 2       # about 40 min on 2 cores
    python -m benchmarks.study_wall --from-sweep sweeps/noise --seeds 0,1,2,3,4 --jobs 2
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks import fresh_clone, head_commit, machine_info
from movgrasp.io import write_json, write_text

#: The goal for one configuration x 3 seeds on this machine kind (2 cores, no GPU) [s].
STUDY_GOAL_S = 8 * 60.0
#: Each ablate job's own record of its times, below the job folder.
RECORD = Path("results") / "ablate.json"
PHASES = ("train", "validate", "evaluate")
_KEYS = ("started", "finished", "total_s", *(f"{p}_s" for p in PHASES))


def _job_order(path: Path) -> tuple[int, str]:
    name = path.parents[1].name
    return (int(name), name) if name.isdigit() else (sys.maxsize, name)


def read_sweep(sweep: Path) -> list[dict[str, Any]]:
    """Every job's time record of a ``movgrasp.ablate`` sweep folder, in job order; ValueError naming the file."""
    paths = sorted(sweep.glob(f"*/{RECORD}"), key=_job_order)
    if not paths:
        raise ValueError(f"{sweep}: no */{RECORD} (not a movgrasp.ablate sweep, or no job of it finished)")
    records = []
    for path in paths:
        try:
            record = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not JSON ({exc.msg})") from None
        missing = [k for k in _KEYS if not isinstance(record.get(k), (int, float)) or isinstance(record.get(k), bool)]
        if missing:
            raise ValueError(f"{path}: missing or non-numeric {', '.join(missing)}")
        records.append({"job": path.parents[1].name, **{k: float(record[k]) for k in _KEYS}})
    return records


def summarize_sweep(records: list[dict[str, Any]], jobs: int, seeds: int, wall_s: float | None = None) -> dict[str, Any]:
    """The sweep's wall time (measured around it, or from the first start to the last end), per phase and per configuration."""
    if jobs < 1 or seeds < 1:
        raise ValueError(f"jobs {jobs} and seeds {seeds} must be >= 1")
    wall = float(wall_s) if wall_s is not None else max(r["finished"] for r in records) - min(r["started"] for r in records)
    busy = sum(r["total_s"] for r in records)
    per_configuration = wall * seeds / len(records)
    return {
        "wall_s": round(wall, 1),
        "jobs_run": len(records),
        "jobs": jobs,
        "seeds_per_configuration": seeds,
        "configuration_s": round(per_configuration, 1),
        "job_s": {r["job"]: {p: round(r[f"{p}_s"], 1) for p in (*PHASES, "total")} for r in records},
        "phase_median_s": {p: round(statistics.median(r[f"{p}_s"] for r in records), 1) for p in (*PHASES, "total")},
        "job_sum_s": round(busy, 1),
        # Of the job slots' time, the share a job was running in (1.0: every slot busy throughout).
        "slot_use": round(busy / (wall * jobs), 3) if wall > 0 else None,
        "goal_s": STUDY_GOAL_S,
        "met": per_configuration <= STUDY_GOAL_S,
    }


def render_markdown(result: dict[str, Any]) -> str:
    m = result["machine"]
    lines = [
        "# Benchmark: one design-study configuration",
        "",
        f"Written by `python -m benchmarks.study_wall` (`make bench-study`) from {result['source']}.",
        "",
        f"- Machine: {m['cpu']} ({m.get('cpu_capability') or 'capability not recorded'} kernels), {m['cores']} cores ({m['cores_usable']} usable), {m['ram_gib']} GiB RAM; "
        f"torch {m['torch']}; load average when written {m['load_average_start']}",
        f"- Commit: {result.get('commit') or 'unknown'}; {result['jobs']} jobs at once"
        + (f"; sweep overrides `{' '.join(result['overrides'])}`" if result.get("overrides") else "")
        + (f"; {result['note']}" if result.get("note") else ""),
        f"- **One configuration × {result['seeds_per_configuration']} seeds: {result['configuration_s'] / 60:.1f} min** "
        f"(goal ≤ {result['goal_s'] / 60:.0f} min {'✓' if result['met'] else '✗'}); the sweep: {result['jobs_run']} jobs "
        f"in {result['wall_s'] / 60:.1f} min, job slots busy {100 * (result['slot_use'] or 0):.0f} % of it"
        + (f"; training data built first in {result['data_s'] / 60:.1f} min (not counted)" if result.get("data_s") else ""),
        "",
        "| job | train s | validate s | evaluate s | total s |",
        "|---|---:|---:|---:|---:|",
    ]
    for job, t in result["job_s"].items():
        lines.append(f"| {job} | {t['train']:.0f} | {t['validate']:.0f} | {t['evaluate']:.0f} | {t['total']:.0f} |")
    med = result["phase_median_s"]
    lines.append(f"| median | {med['train']:.0f} | {med['validate']:.0f} | {med['evaluate']:.0f} | {med['total']:.0f} |")
    lines.append("")
    return "\n".join(lines)


def _run(cmd: list[str], cwd: Path, env: dict[str, str], log_path: Path, what: str) -> float:
    """Run ``cmd`` with its output in ``log_path``; its wall time [s], or SystemExit naming the log."""
    start = time.perf_counter()
    with open(log_path, "w") as log:
        code = subprocess.run(cmd, cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT).returncode
    if code != 0:
        raise SystemExit(f"{what} in {cwd} failed (exit {code}); see {log_path}")
    return time.perf_counter() - start


def run_study(repo: Path, clone: Path, seeds: list[int], jobs: int, overrides: list[str],
              data: tuple[Path, Path] | None) -> dict[str, Any]:
    """Clone ``repo``'s HEAD into ``clone`` and run the sweep there; its folder, wall time and data time."""
    env = fresh_clone(repo, clone, "--clone")
    data_s = None
    if data is None:
        data_s = _run(["dvc", "repro", "augment"], clone, env, clone / "data.log", "dvc repro augment")
        raw, datasets = clone / "data" / "raw", clone / "data" / "datasets"
    else:
        raw, datasets = data
    sweep = clone / "sweeps" / "bench"
    cmd = [sys.executable, "-m", "movgrasp.ablate", "-m", "experiment=ablation", f"seed={','.join(map(str, seeds))}",
           f"hydra.launcher.n_jobs={jobs}", f"paths.raw={raw}", f"paths.datasets={datasets}", f"hydra.sweep.dir={sweep}",
           *overrides]
    wall = _run(cmd, clone, env, clone / "study.log", "the design-study sweep")
    return {"sweep": sweep, "wall_s": wall, "data_s": data_s, "commit": head_commit(clone)}


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(s) for s in text.split(",")]
    except ValueError:
        raise SystemExit(f"--seeds {text!r}: expected comma-separated integers such as 0,1,2") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise SystemExit(f"--seeds {text!r}: expected distinct non-negative integers")
    return seeds


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.study_wall", description=__doc__.splitlines()[0])
    ap.add_argument("--repo", type=Path, default=Path("."), help="the repository whose HEAD is cloned")
    ap.add_argument("--clone", type=Path, help="where to clone and run (must not exist; default: a new temporary folder)")
    ap.add_argument("--seeds", default="0,1,2", help="training seeds of the configuration (with --from-sweep: those of each configuration)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="jobs at once (default: every core)")
    ap.add_argument("--datasets", type=Path, help="use this folder's proposed.npz/test.npz instead of building the data (needs --raw)")
    ap.add_argument("--raw", type=Path, help="with --datasets: the teaching logs (the slow demonstrations for the attention figures)")
    ap.add_argument("--from-sweep", type=Path, help="a finished movgrasp.ablate sweep folder: its figures, no new run")
    ap.add_argument("--commit", help="with --from-sweep: the commit the sweep ran")
    ap.add_argument("--note", default="", help="conditions worth recording (for example other work beside the run)")
    ap.add_argument("--out", type=Path, default=Path("reports"), help="folder for benchmarks_study.json and .md")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides of the configuration, e.g. train.joint_noise_std=0.1")
    args = ap.parse_args(argv)
    if args.jobs < 1:
        raise SystemExit(f"--jobs {args.jobs}: must be >= 1")
    if (args.datasets is None) != (args.raw is None):
        raise SystemExit("--datasets and --raw go together (the training data and the logs it was built from)")
    wall_s = data_s = None
    if args.from_sweep is not None:
        if not args.from_sweep.is_dir():
            raise SystemExit(f"--from-sweep {args.from_sweep}: not a folder")
        seeds = len(_seeds(args.seeds))
        sweep, commit, source = args.from_sweep, args.commit, f"the sweep {args.from_sweep}"
    else:
        import tempfile

        seed_list = _seeds(args.seeds)
        seeds = len(seed_list)
        clone = (args.clone or Path(tempfile.mkdtemp(prefix="movgrasp-study-")) / "repo").resolve()
        data = (args.raw.resolve(), args.datasets.resolve()) if args.datasets is not None else None
        started = time.strftime("%Y-%m-%d %H:%M")
        ran = run_study(args.repo.resolve(), clone, seed_list, args.jobs, args.overrides, data)
        sweep, wall_s, data_s, commit = ran["sweep"], ran["wall_s"], ran["data_s"], ran["commit"]
        source = f"a fresh clone run at {started} ({clone})"
    try:
        records = read_sweep(sweep)
        summary = summarize_sweep(records, args.jobs, seeds, wall_s)
    except ValueError as exc:
        raise SystemExit(f"--from-sweep: {exc}" if args.from_sweep else str(exc)) from None
    result = {**summary, "machine": machine_info(), "commit": commit, "source": source, "note": args.note,
              "overrides": list(args.overrides), "data_s": round(data_s, 1) if data_s else None}
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "benchmarks_study.json", result)
    write_text(args.out / "benchmarks_study.md", render_markdown(result))
    print(f"design study: {result['configuration_s'] / 60:.1f} min per configuration x {seeds} seeds "
          f"(goal {STUDY_GOAL_S / 60:.0f} min); wrote {args.out}/benchmarks_study.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
