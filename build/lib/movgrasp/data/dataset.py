"""Training datasets: augmented sequences stored as indices into unique source frames.

One ``.npz`` per dataset (``proposed``, ``conventional``, ``test``; paper IV-B), written by
the ``augment`` stage. Augmentation (section III-A, :mod:`movgrasp.data.augmentation`)
only re-indexes the steps of the source logs, so each source frame is stored once in
``frames`` and every sequence step points at one through ``frame_index``:

===============  ========  ===============  ===============================================
key              dtype     shape            meaning
===============  ========  ===============  ===============================================
``frames``       uint8     [F, H, W, 3]     every step of every source log, in source order
                                            (source s owns rows ``frame_offset``...)
``frame_index``  int32     [N, T]           row of ``frames`` seen at each sequence step
``joints``       float32   [N, T, 5]        measured joints at each step
``commands``     float32   [N, T, 5]        command sent at each step (the training target)
``mask``         bool      [N, T]           True on real steps, False on the end padding
``source``       int32     [N]              source log of each sequence (``meta.sources``)
``speed_ratio``  float32   [N]              speed ratio applied (1 = taught speed)
``delay_steps``  int32     [N]              phase shift in steps (> 0 later, < 0 earlier)
``meta``         str (0-d) JSON object      ``name``, ``fps``, ``length``, ``sources``
                                            (``file``, ``steps``, ``frame_offset``, ``meta``),
                                            ``config``, ``cropped_steps`` [N], ``format``;
                                            with speed changes also ``speed_changes`` [N]:
                                            null or ``{to, at_step}`` (``speed_ratio`` is
                                            then the ratio before the change)
===============  ========  ===============  ===============================================

Step t of a sequence is played at ``t / fps`` seconds (the 10 Hz grid). Files never hold
pickles; :func:`load_dataset` validates every key and names the file and key in errors.

Building datasets from the raw teaching logs is :mod:`movgrasp.data.building`.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from movgrasp.data.augmentation import MIN_STEPS
from movgrasp.data.episode import JOINT_DIM, check_dtypes, load_arrays_and_meta, member_header
from movgrasp.errors import DataFormatError
from movgrasp.io import atomic_path

#: Version of the file layout documented above, stored as ``meta["format"]``.
FORMAT_VERSION = 1

KEYS = ("frames", "frame_index", "joints", "commands", "mask", "source", "speed_ratio", "delay_steps", "meta")
_DTYPES = {
    "frames": np.dtype(np.uint8),
    "frame_index": np.dtype(np.int32),
    "joints": np.dtype(np.float32),
    "commands": np.dtype(np.float32),
    "mask": np.dtype(bool),
    "source": np.dtype(np.int32),
    "speed_ratio": np.dtype(np.float32),
    "delay_steps": np.dtype(np.int32),
}
_META_KEYS = ("name", "fps", "length", "sources", "config", "cropped_steps", "format")


@dataclass
class SequenceBatch:
    """Sequences ``ids`` with the frames they use gathered once (for encoding each frame once).

    ``frames[frame_index[b, t]]`` is the image of sequence ``ids[b]`` at step t; ``frames``
    holds each distinct source frame of the batch once, so an image encoder runs on
    ``U <= B * T`` images and its features are gathered with ``frame_index``.
    """

    ids: np.ndarray  # int64 [B] sequence numbers in the dataset
    frames: np.ndarray  # uint8 [U, H, W, 3] distinct frames used by the batch
    frame_index: np.ndarray  # int64 [B, T] row of ``frames`` at each step
    joints: np.ndarray  # float32 [B, T, 5]
    commands: np.ndarray  # float32 [B, T, 5]
    mask: np.ndarray  # bool [B, T]
    change_step: np.ndarray  # int64 [B] last step before the belt's speed changes (``change_steps``); -1 = none


@dataclass
class SequenceDataset:
    """An augmented dataset (module docstring has the format); ``N`` sequences of ``T`` steps."""

    frames: np.ndarray
    frame_index: np.ndarray
    joints: np.ndarray
    commands: np.ndarray
    mask: np.ndarray
    source: np.ndarray
    speed_ratio: np.ndarray
    delay_steps: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.frame_index.shape[0])

    @property
    def length(self) -> int:
        """Steps per sequence, T."""
        return int(self.frame_index.shape[1])

    @property
    def name(self) -> str:
        return str(self.meta.get("name", ""))

    @property
    def fps(self) -> float:
        return float(self.meta["fps"])

    @property
    def timestamps(self) -> np.ndarray:
        """float64 [T]: step t is played at ``t / fps`` seconds (the rewritten time grid)."""
        return np.arange(self.length, dtype=np.float64) / self.fps

    @property
    def change_steps(self) -> np.ndarray:
        """int64 [N]: the last step of each sequence played before its speed change; -1 without one.

        ``meta.speed_changes[i].at_step`` is the first step played at the new ratio: its frame is
        still the one the old ratio shows, and the first frame that differs is the step after it.
        """
        changes = self.meta.get("speed_changes") or [None] * len(self)
        return np.asarray([-1 if c is None else int(c["at_step"]) for c in changes], dtype=np.int64)

    def images(self, i: int) -> np.ndarray:
        """uint8 [T, H, W, 3]: the image seen at each step of sequence ``i`` (a copy)."""
        return self.frames[self.frame_index[i]]

    def iter_sequences(self) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """Yield ``(frame_index [T], joints [T, 5], commands [T, 5], mask [T])`` per sequence.

        Images are not copied: index ``self.frames`` (or features computed once per row of
        it) with ``frame_index``.
        """
        for i in range(len(self)):
            yield self.frame_index[i], self.joints[i], self.commands[i], self.mask[i]

    def batch(self, ids: Sequence[int] | np.ndarray) -> SequenceBatch:
        """Gather sequences ``ids`` with each distinct frame they use once (:class:`SequenceBatch`)."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        used, local = np.unique(self.frame_index[ids], return_inverse=True)
        return SequenceBatch(
            ids=ids,
            frames=self.frames[used],
            frame_index=local.reshape(len(ids), self.length).astype(np.int64),
            joints=self.joints[ids],
            commands=self.commands[ids],
            mask=self.mask[ids],
            change_step=self.change_steps[ids],
        )

    def validate(self, where: str = "dataset") -> "SequenceDataset":
        """Check every documented invariant; raise :class:`DataFormatError` naming ``where`` and the key."""
        check_dtypes(self, _DTYPES, where)
        if self.frames.ndim != 4 or self.frames.shape[0] < 1 or self.frames.shape[3] != 3:
            raise DataFormatError(f"{where}: key 'frames' has shape {self.frames.shape}, expected [F >= 1, H, W, 3]")
        if self.frame_index.ndim != 2:
            raise DataFormatError(f"{where}: key 'frame_index' has shape {self.frame_index.shape}, expected [N, T]")
        n, t = self.frame_index.shape
        if n < 1 or t < MIN_STEPS:
            raise DataFormatError(
                f"{where}: key 'frame_index' has shape {self.frame_index.shape}; "
                f"need at least 1 sequence of at least {MIN_STEPS} steps"
            )
        expected = {
            "joints": (n, t, JOINT_DIM),
            "commands": (n, t, JOINT_DIM),
            "mask": (n, t),
            "source": (n,),
            "speed_ratio": (n,),
            "delay_steps": (n,),
        }
        for key, shape in expected.items():
            if getattr(self, key).shape != shape:
                raise DataFormatError(f"{where}: key '{key}' has shape {getattr(self, key).shape}, expected {list(shape)}")
        for key in ("joints", "commands", "speed_ratio"):
            if not np.isfinite(getattr(self, key)).all():
                raise DataFormatError(f"{where}: key '{key}' holds NaN or Inf")
        if (self.speed_ratio < 1).any():
            raise DataFormatError(f"{where}: key 'speed_ratio' holds values < 1 (only down-sampling is allowed)")
        self._validate_meta(where, t)
        sources = self.meta["sources"]
        if self.source.min() < 0 or self.source.max() >= len(sources):
            raise DataFormatError(f"{where}: key 'source' holds indices outside [0, {len(sources)}) (meta.sources)")
        lo = np.array([s["frame_offset"] for s in sources], dtype=np.int64)[self.source][:, None]
        hi = lo + np.array([s["steps"] for s in sources], dtype=np.int64)[self.source][:, None]
        if (self.frame_index < lo).any() or (self.frame_index >= hi).any():
            raise DataFormatError(
                f"{where}: key 'frame_index' points outside the frames of its source "
                "(meta.sources[source].frame_offset + [0, steps))"
            )
        real = self.mask.sum(axis=1)
        prefix = np.arange(t)[None, :] < real[:, None]
        if (self.mask != prefix).any() or (real < MIN_STEPS).any():
            raise DataFormatError(
                f"{where}: key 'mask' must be True on the first real steps (at least {MIN_STEPS}) "
                "and False on the end padding only"
            )
        last = real - 1
        rows = np.arange(n)
        for key in ("frame_index", "joints", "commands"):
            value = getattr(self, key)
            tail = value[rows, last][:, None]
            if ((value != tail) & ~self.mask.reshape(n, t, *([1] * (value.ndim - 2)))).any():
                raise DataFormatError(f"{where}: key '{key}' is not the last real step repeated on the end padding")
        return self

    def _validate_meta(self, where: str, t: int) -> None:
        meta = self.meta
        if not isinstance(meta, dict):
            raise DataFormatError(f"{where}: key 'meta' must be a JSON object")
        for key in _META_KEYS:
            if key not in meta:
                raise DataFormatError(f"{where}: key 'meta' lacks '{key}' (expected: {', '.join(_META_KEYS)})")
        if meta["format"] != FORMAT_VERSION:
            raise DataFormatError(f"{where}: meta.format is {meta['format']!r}; this reader knows {FORMAT_VERSION}")
        if not isinstance(meta["name"], str):
            raise DataFormatError(f"{where}: meta.name must be a string")
        fps = meta["fps"]
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not fps > 0:
            raise DataFormatError(f"{where}: meta.fps must be a positive number, got {fps!r}")
        if meta["length"] != t:
            raise DataFormatError(f"{where}: meta.length is {meta['length']!r} but sequences have {t} steps")
        sources = meta["sources"]
        if not isinstance(sources, list) or not sources:
            raise DataFormatError(f"{where}: meta.sources must be a non-empty list")
        for j, entry in enumerate(sources):
            ok = (
                isinstance(entry, dict)
                and isinstance(entry.get("file"), str)
                and isinstance(entry.get("meta"), dict)
                and all(_is_int(entry.get(k)) for k in ("steps", "frame_offset"))
            )
            if not ok:
                raise DataFormatError(
                    f"{where}: meta.sources[{j}] must be {{file: str, steps: int, frame_offset: int, meta: {{}}}}"
                )
            rows = self.frames.shape[0]
            if entry["frame_offset"] < 0 or entry["steps"] < 1 or entry["frame_offset"] + entry["steps"] > rows:
                raise DataFormatError(f"{where}: meta.sources[{j}] frames lie outside key 'frames' ({rows} rows)")
        cropped = meta["cropped_steps"]
        if not isinstance(cropped, list) or len(cropped) != len(self.frame_index):
            raise DataFormatError(f"{where}: meta.cropped_steps must list one integer per sequence")
        if not isinstance(meta["config"], dict):
            raise DataFormatError(f"{where}: meta.config must be a JSON object")
        changes = meta.get("speed_changes")
        if changes is not None:
            ok = isinstance(changes, list) and len(changes) == len(self.frame_index) and all(
                c is None or (isinstance(c, dict) and _is_int(c.get("at_step")) and c["at_step"] >= 0
                              and isinstance(c.get("to"), (int, float)) and not isinstance(c.get("to"), bool))
                for c in changes
            )
            if not ok:
                raise DataFormatError(
                    f"{where}: meta.speed_changes must list, per sequence, null or {{to: ratio, at_step: step >= 0}}"
                )


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def save_dataset(path: str | Path, ds: SequenceDataset) -> Path:
    """Validate ``ds`` and write it atomically to ``path`` (format in the module docstring)."""
    path = Path(path)
    ds.validate(str(path))
    try:
        meta = json.dumps(ds.meta, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise DataFormatError(f"{path}: key 'meta' is not JSON-serialisable: {exc}") from None
    arrays = {key: getattr(ds, key) for key in _DTYPES}
    # np.savez straight into the atomic temp file: no second in-memory copy of the archive
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, allow_pickle=False, meta=np.array(meta), **arrays)
    return path


def load_dataset(path: str | Path) -> SequenceDataset:
    """Read and validate a dataset file; errors name the file and the key."""
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise DataFormatError(f"{where}: no such file")
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
    except (zipfile.BadZipFile, OSError) as exc:
        raise DataFormatError(f"{where}: not an .npz archive ({exc})") from None
    expected = {f"{key}.npy" for key in KEYS}
    for key in KEYS:
        if f"{key}.npy" not in names:
            raise DataFormatError(f"{where}: missing key '{key}' (expected keys: {', '.join(KEYS)})")
    extra = sorted(names - expected)
    if extra:
        raise DataFormatError(f"{where}: unexpected entries {extra} (expected keys: {', '.join(KEYS)})")
    try:
        with zipfile.ZipFile(path) as archive:
            for key in KEYS:  # sizes from the headers: nothing is allocated for a corrupt file
                member_header(archive, f"{key}.npy", where)
    except (zipfile.BadZipFile, OSError) as exc:
        raise DataFormatError(f"{where}: not an .npz archive ({exc})") from None
    arrays, meta = load_arrays_and_meta(path, tuple(KEYS), where)
    return SequenceDataset(meta=meta, **arrays).validate(where)
