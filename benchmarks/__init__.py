"""Benchmarks of every stage of the pipeline (``make bench`` = ``python -m benchmarks``).

Writes ``reports/benchmarks.json`` and ``reports/benchmarks.md``: the machine, the library
versions, and the median and spread of repeated timings of the twin (render, physics,
closed-loop episode and its floor), the policies (one control step per model kind, and a
causal Transformer for the paper's real-time argument, section I / V), augmentation
(section III-A), training (section III-B), the Table I evaluation grid (section V-A) and a
no-op ``dvc repro``. ``docs/benchmarks.md`` explains each key and its target.

Modules, one per measured concept:

``world``      render, physics alone, closed-loop episode, the episode's floor
``policy``     policy steps of each model kind, the causal Transformer comparison
``pipeline``   teaching logs, augmentation, training, evaluation grid, lock-step speed-up, repro
``report``     targets, the JSON document and the markdown table
``profiling``  cProfile of one episode / one lock-step batch (``--profile``)

Two wall-time benchmarks run apart from ``make bench``, each in a fresh clone of HEAD:
``repro_wall`` (``make bench-repro``, the full paper repro) and ``study_wall``
(``make bench-study``, one design-study configuration over three seeds).
"""

from __future__ import annotations

import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402


def summarize(samples: Sequence[float], digits: int = 6) -> dict[str, Any]:
    """Median and spread of repeated timings: ``median``, ``p10``, ``p90``, ``p99``, ``min``, ``max``, ``n``."""
    values = np.asarray([float(s) for s in samples], dtype=np.float64)
    if values.size == 0:
        raise ValueError("summarize: no samples")
    q = np.percentile(values, [10, 50, 90, 99])
    out = {
        "median": float(q[1]),
        "p10": float(q[0]),
        "p90": float(q[2]),
        "p99": float(q[3]),
        "min": float(values.min()),
        "max": float(values.max()),
        "n": int(values.size),
    }
    return {k: (round(v, digits) if isinstance(v, float) else v) for k, v in out.items()}


def repeat(fn: Callable[[], Any], n: int, warmup: int = 0, scale: float = 1.0) -> list[float]:
    """Run ``fn`` ``warmup`` times untimed, then ``n`` times; return the wall times x ``scale``."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(n):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * scale)
    return times


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _ram_gib() -> float | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemTotal:"):
                    return round(int(line.split()[1]) / 1024**2, 1)
    except OSError:
        pass
    return None


def _version(module: str) -> str | None:
    try:
        from importlib.metadata import version

        return version(module)
    except Exception:  # noqa: BLE001 - a missing distribution is reported as None
        return None


def _cpu_capability() -> str | None:
    """The vector instruction set torch's CPU kernels run with (``AVX2``, ``AVX512``, ...).

    Training results differ in the last bits between capabilities, and the difference grows
    over a run: a run is bit-for-bit repeatable on machines of the same capability only.
    """
    try:
        import torch
    except ImportError:
        return None
    return str(torch.backends.cpu.get_cpu_capability())


def machine_info() -> dict[str, Any]:
    """CPU model, cores, RAM, Python, library versions and the load average now."""
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "cpu": _cpu_model(),
        "cpu_capability": _cpu_capability(),
        "cores": os.cpu_count(),
        "cores_usable": affinity,
        "ram_gib": _ram_gib(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "torch": _version("torch"),
        "mujoco": _version("mujoco"),
        "pytorch_lightning": _version("pytorch-lightning"),
        "numpy": _version("numpy"),
        "dvc": _version("dvc"),
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
        "load_average_start": load,
    }


def finite(value: float) -> float | None:
    """``value`` rounded, or None when it is not a finite number (JSON has no NaN)."""
    return round(float(value), 6) if value is not None and math.isfinite(float(value)) else None


def head_commit(repo: Path) -> str | None:
    """The short hash of ``repo``'s HEAD, or None outside a git checkout."""
    try:
        return subprocess.run(["git", "-C", str(repo), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def fresh_clone(repo: Path, clone: Path, key: str) -> dict[str, str]:
    """Clone ``repo``'s HEAD into ``clone`` (which must not exist; ``key`` names the option) with its venv.

    Returns the environment for commands run there: the clone's ``src`` first on the path and
    this interpreter's folder first on ``PATH`` (so ``dvc`` and ``python`` are this venv's).
    """
    if clone.exists():
        raise SystemExit(f"{key} {clone}: already exists (a fresh clone is the point of the figure)")
    subprocess.run(["git", "clone", "--quiet", str(repo), str(clone)], check=True)
    venv = (repo / ".venv").resolve()
    if venv.is_dir():
        (clone / ".venv").symlink_to(venv)
    return {**os.environ, "PYTHONPATH": str(clone / "src"), "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
