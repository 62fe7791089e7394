"""The resume cache of an evaluation: each finished batch kept in ``out_dir/.partial/`` under a fingerprint."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


PARTIAL_DIR = ".partial"
#: Bump when a change here changes what a finished batch holds (invalidates .partial/).
#: 2: ``Policy.step`` became batch-invariant (other bits than version 1's batches).
PARTIAL_VERSION = 2
def _partial_paths(partial: Path, fingerprint: str, key: int) -> tuple[Path, Path]:
    stem = f"{fingerprint[:16]}-{key:05d}"
    return partial / f"{stem}.json", partial / f"{stem}.npz"


def _save_batch(partial: Path, fingerprint: str, key: int, summaries: list[dict[str, Any]]) -> None:
    from movgrasp.io import save_npz, write_json

    json_path, npz_path = _partial_paths(partial, fingerprint, key)
    media = {f"images_{i}": s["images"] for i, s in enumerate(summaries) if "images" in s}
    for i, s in enumerate(summaries):
        media.update({f"trace_{i}_{name}": value for name, value in s.get("trace", {}).items()})
    if media:
        save_npz(npz_path, compress=True, **media)
    plain = [{k: v for k, v in s.items() if k not in ("images", "trace")} for s in summaries]
    write_json(json_path, {"fingerprint": fingerprint, "batch": key, "summaries": plain, "media": sorted(media)})


def _load_batch(partial: Path, fingerprint: str, key: int, size: int) -> list[dict[str, Any]] | None:
    json_path, npz_path = _partial_paths(partial, fingerprint, key)
    if not json_path.is_file():
        return None
    try:
        data = json.loads(json_path.read_text(encoding="utf-8"))
        summaries = data["summaries"]
        if data.get("fingerprint") != fingerprint or len(summaries) != size:
            return None
        if data["media"]:
            with np.load(npz_path, allow_pickle=False) as npz:
                for name in data["media"]:
                    kind, index, *rest = name.split("_", 2)
                    if kind == "trace":
                        summaries[int(index)].setdefault("trace", {})[rest[0]] = npz[name]
                    else:
                        summaries[int(index)]["images"] = npz[name]
    except (OSError, ValueError, KeyError, json.JSONDecodeError):
        return None  # an unreadable leftover: run that batch again
    return summaries
