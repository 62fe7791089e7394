"""Shared entry-point behaviour of the five pipeline stages.

A stage body parses its config into library dataclasses and calls the library. Errors
the user can fix become one line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import sys
from typing import Any, Callable, Mapping, TypeVar

T = TypeVar("T")

EXIT_USER_ERROR = 2


def run_stage(stage: str, body: Callable[[], T]) -> T:
    """Run ``body``; turn a :class:`~movgrasp.errors.MovgraspError` or config error into one line."""
    from omegaconf.errors import OmegaConfBaseException

    from movgrasp.errors import MovgraspError

    try:
        return body()
    except (MovgraspError, OmegaConfBaseException) as exc:
        message = " ".join(str(exc).split())
        print(f"movgrasp {stage}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USER_ERROR) from None


def run_identity(config: Mapping[str, Any]) -> tuple[str, str, int]:
    """The (method, model, seed) of a one-run stage's resolved config, each checked (ConfigError naming the key)."""
    from movgrasp.errors import ConfigError

    names = []
    for key in ("method", "model"):
        value = config.get(key)
        if not isinstance(value, str) or not value or "/" in value or value.startswith("."):
            raise ConfigError(f"{key}: {value!r} must be a plain name (a file stem)")
        names.append(value)
    seed = config.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed: {seed!r} must be a non-negative integer")
    return names[0], names[1], seed


def require_paths(config: Mapping[str, Any], *keys: str) -> dict[str, str]:
    """``paths.<key>`` of a resolved config for each of ``keys``, each a folder path (ConfigError naming the key)."""
    from movgrasp.errors import ConfigError

    paths = config.get("paths") or {}
    for key in keys:
        if not isinstance(paths.get(key), str):
            raise ConfigError(f"paths.{key}: missing (a folder path)")
    return {key: paths[key] for key in keys}


def require_sim(config: Mapping[str, Any], stage: str) -> None:
    """Refuse ``robot.backend`` other than the twin for a stage that runs many trials unattended."""
    from movgrasp.errors import ConfigError

    if (config.get("robot") or {}).get("backend", "sim") != "sim":
        raise ConfigError(f"robot.backend: the {stage} stage runs in the twin only (sim)")


def output_root(default: str) -> str:
    """Where a stage writes: ``default`` normally, the job's own folder in a Hydra multirun.

    Sweeps (``python -m movgrasp.train -m model=lstm,gru``) therefore never overwrite
    each other or the pipeline's outputs; inputs are still read from their usual paths.
    """
    from pathlib import Path

    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode
    except ImportError:  # pragma: no cover - hydra is a dependency
        return default
    if HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN:
        return str(Path(HydraConfig.get().runtime.output_dir) / default)
    return default
