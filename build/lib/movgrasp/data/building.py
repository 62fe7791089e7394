"""Building training datasets from the raw teaching logs (the ``augment`` stage's library).

:func:`load_sources` reads one teach set's logs into a :class:`SourceSet` (every log's
frames concatenated once); :func:`build_dataset` applies the augmentation grid of one
:class:`~movgrasp.data.augmentation.DatasetSpec` (paper III-A) to it, giving a
:class:`~movgrasp.data.dataset.SequenceDataset` whose ``frame_index`` points into those
frames; :func:`build_datasets` and :func:`write_datasets` do every dataset of an
``augment`` config, checked first by :func:`check_config`. The file format is
:mod:`movgrasp.data.dataset`.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from movgrasp.data.augmentation import (
    MIN_STEPS, AugmentConfig, DatasetSpec, augmentation_grid, check_changes, check_spec, grasp_step, joint_steps,
)
from movgrasp.data.dataset import FORMAT_VERSION, SequenceDataset, _is_int, save_dataset
from movgrasp.data.episode import JOINT_DIM, Episode, list_episodes, read_episode
from movgrasp.errors import ConfigError, DataFormatError, UpstreamMissingError
from movgrasp.io import write_json


def _images_header(path: Path) -> tuple[int, ...]:
    """Shape of ``images`` in a raw log, read from the npy header without loading data."""
    try:
        with zipfile.ZipFile(path) as archive, archive.open("images.npy") as fh:
            version = np.lib.format.read_magic(fh)
            reader = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
            if version not in reader:
                raise ValueError(f"unsupported npy version {version}")
            shape, _, _ = reader[version](fh)
    except (KeyError, ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise DataFormatError(f"{path}: key 'images' is missing or unreadable ({exc})") from None
    return tuple(int(x) for x in shape)


@dataclass
class SourceSet:
    """The raw logs of one teach set, concatenated: step t of log s is row ``offsets[s] + t``."""

    files: list[Path]  # the logs, sorted by name
    frames: np.ndarray  # uint8 [F, H, W, 3]
    joints: np.ndarray  # float32 [F, 5]
    commands: np.ndarray  # float32 [F, 5]
    lengths: list[int]  # steps per log
    metas: list[dict[str, Any]]  # each log's meta

    @property
    def offsets(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.lengths)[:-1]]).astype(np.int64)

    @classmethod
    def from_episodes(cls, files: Sequence[str | Path], episodes: Sequence[Episode]) -> "SourceSet":
        """Concatenate in-memory episodes (``files`` name them in errors and in the metadata)."""
        files = [Path(f) for f in files]
        if len(files) != len(episodes):
            raise ConfigError(f"SourceSet: {len(files)} file names for {len(episodes)} episodes")
        if not episodes:
            return cls(files, np.zeros((0, 1, 1, 3), np.uint8), np.zeros((0, JOINT_DIM), np.float32),
                       np.zeros((0, JOINT_DIM), np.float32), [], [])
        for path, ep in zip(files, episodes):
            _check_same(path, ep.length, tuple(ep.images.shape[1:]), files[0], episodes[0].length,
                        tuple(episodes[0].images.shape[1:]), "augment")
        return cls(
            files,
            np.concatenate([ep.images for ep in episodes]),
            np.concatenate([ep.joints for ep in episodes]),
            np.concatenate([ep.commands for ep in episodes]),
            [ep.length for ep in episodes],
            [ep.meta for ep in episodes],
        )


def _check_same(path, steps, image_shape, first_path, first_steps, first_shape, key) -> None:
    if steps != first_steps:
        raise DataFormatError(
            f"{path}: {steps} steps but {Path(first_path).name} has {first_steps}; "
            f"all sources of {key} must have the same length"
        )
    if image_shape != first_shape:
        raise DataFormatError(
            f"{path}: images of size {list(image_shape)} but {Path(first_path).name} has {list(first_shape)}; "
            f"all sources of {key} must have the same image size"
        )


def load_sources(folder: str | Path, key: str = "augment") -> SourceSet:
    """Read every raw log in ``folder`` (sorted by name) into one :class:`SourceSet`.

    All logs must share length and image size (checked from the file headers before any
    image is read); each log is copied into one preallocated frame buffer as it is read,
    so memory peaks near the size of the frames. Raises :class:`UpstreamMissingError` if
    the folder is absent, :class:`DataFormatError` naming the folder when it holds no log
    and naming the file that differs from the first.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise UpstreamMissingError(str(folder), "teach")
    files = list_episodes(folder)
    if not files:
        raise DataFormatError(f"{folder}: no teaching logs (*.npz) for {key}; the source set is empty")
    headers = [_images_header(p) for p in files]
    for path, shape in zip(files, headers):
        if len(shape) != 4:
            read_episode(path)  # names the problem
        _check_same(path, shape[0], shape[1:], files[0], headers[0][0], headers[0][1:], key)
    steps, image_shape = headers[0][0], headers[0][1:]
    total = steps * len(files)
    frames = np.empty((total, *image_shape), dtype=np.uint8)
    joints = np.empty((total, JOINT_DIM), dtype=np.float32)
    commands = np.empty((total, JOINT_DIM), dtype=np.float32)
    metas = []
    for s, path in enumerate(files):
        ep = read_episode(path, image_shape=image_shape)
        rows = slice(s * steps, (s + 1) * steps)
        frames[rows], joints[rows], commands[rows] = ep.images, ep.joints, ep.commands
        metas.append(ep.meta)
        del ep
    return SourceSet(files, frames, joints, commands, [steps] * len(files), metas)


def _check_fps(sources: SourceSet, fps: float) -> None:
    for path, meta in zip(sources.files, sources.metas):
        got = meta.get("fps")
        if got is not None and (isinstance(got, bool) or not isinstance(got, (int, float)) or abs(got - fps) > 1e-9):
            raise DataFormatError(
                f"{path}: meta.fps is {got!r} but augment.fps is {fps:g}; sources must share the control rate"
            )


def build_dataset(
    name: str,
    spec: DatasetSpec,
    sources: SourceSet,
    length: int | None = 140,
    crop_delayed_tail: bool = True,
    fps: float = 10.0,
    joint_timing: str = "kept_step",
) -> SequenceDataset:
    """Augment ``sources`` over ``spec``'s grid (paper III-A) into a :class:`SequenceDataset`.

    Sequences are ordered source-major, then speed ratio, then delay, as listed in
    ``spec``. The dataset's ``frames`` is ``sources.frames`` itself (not a copy): datasets
    built from one source set share it. Config errors name ``augment.<name>.<field>``.
    """
    key = f"augment.{name}"
    if not sources.lengths:
        raise DataFormatError(f"{key}: the source set '{spec.source}' is empty")
    for path, n in zip(sources.files, sources.lengths):
        _check_same(path, n, (), sources.files[0], sources.lengths[0], (), key)
    _check_fps(sources, fps)
    offsets = sources.offsets
    grasps = [grasp_step(sources.commands[o:o + n, JOINT_DIM - 1]) for o, n in zip(offsets, sources.lengths)]
    grid = augmentation_grid(
        sources.lengths, spec.speed_ratios, spec.delay_steps, length, crop_delayed_tail,
        key=key, length_key="augment.length",
        speed_changes=spec.speed_changes, change_leads_s=spec.change_leads_s, grasp_steps=grasps, fps=fps,
    )
    source = np.array([e.source for e in grid], dtype=np.int32)
    frame_index = (offsets[source][:, None] + np.stack([e.steps for e in grid])).astype(np.int32)
    joint_index = offsets[source][:, None] + np.stack([joint_steps(e.steps, joint_timing, e.mask) for e in grid])
    meta = {
        "format": FORMAT_VERSION,
        "name": name,
        "fps": float(fps),
        "length": int(frame_index.shape[1]),
        "sources": [
            {"file": f"{spec.source}/{Path(p).name}", "steps": int(n), "frame_offset": int(o), "meta": m}
            for p, n, o, m in zip(sources.files, sources.lengths, offsets, sources.metas)
        ],
        "config": {
            "source": spec.source,
            "speed_ratios": [float(r) for r in spec.speed_ratios],
            "delay_steps": [int(d) for d in spec.delay_steps],
            "length": length,
            "crop_delayed_tail": bool(crop_delayed_tail),
        },
        "cropped_steps": [int(e.cropped_steps) for e in grid],
    }
    if joint_timing != "kept_step":  # this project's option; absent from the paper's datasets (their bytes stay as they were)
        meta["config"]["joint_timing"] = joint_timing
    if spec.speed_changes:  # this project's extension; absent from the paper's datasets (their bytes stay as they were)
        meta["config"]["speed_changes"] = [[float(a), float(b)] for a, b in spec.speed_changes]
        meta["config"]["change_leads_s"] = [float(x) for x in spec.change_leads_s]
        meta["speed_changes"] = [
            None if e.speed_ratio_to is None else {"to": e.speed_ratio_to, "at_step": e.change_output_step} for e in grid
        ]
    return SequenceDataset(
        frames=sources.frames,
        frame_index=frame_index,
        joints=sources.joints[joint_index],
        commands=sources.commands[frame_index],
        mask=np.stack([e.mask for e in grid]),
        source=source,
        speed_ratio=np.array([e.speed_ratio for e in grid], dtype=np.float32),
        delay_steps=np.array([e.delay_steps for e in grid], dtype=np.int32),
        meta=meta,
    )


def check_config(config: AugmentConfig) -> None:
    """Reject a bad ``augment`` config before any file is read (errors name the key)."""
    if isinstance(config.fps, bool) or not isinstance(config.fps, (int, float)) or not config.fps > 0:
        raise ConfigError(f"augment.fps: must be a positive number [Hz], got {config.fps!r}")
    joint_steps(np.zeros(1, np.int64), config.joint_timing)  # a bad value names augment.joint_timing
    if config.length is not None and (not _is_int(config.length) or config.length < MIN_STEPS):
        raise ConfigError(f"augment.length: must be an integer >= {MIN_STEPS} or null, got {config.length!r}")
    if not _is_int(config.figure_joint) or not 0 <= config.figure_joint < JOINT_DIM:
        raise ConfigError(
            f"augment.figure_joint: must be a joint number in [0, {JOINT_DIM}), got {config.figure_joint!r}"
        )
    for name, spec in config.datasets().items():
        if not isinstance(spec.source, str) or not spec.source or "/" in spec.source or spec.source.startswith("."):
            raise ConfigError(f"augment.{name}.source: must name a folder of {config.input_dir}, got {spec.source!r}")
        check_spec(spec.speed_ratios, spec.delay_steps, key=f"augment.{name}")
        check_changes(spec.speed_changes, spec.change_leads_s, key=f"augment.{name}")


def build_datasets(config: AugmentConfig) -> dict[str, SequenceDataset]:
    """Build every dataset of ``config`` in memory (nothing is written; any error stops all)."""
    check_config(config)
    cache: dict[str, SourceSet] = {}
    out = {}
    for name, spec in config.datasets().items():
        if spec.source not in cache:
            cache[spec.source] = load_sources(Path(config.input_dir) / spec.source, key=f"augment.{name}")
        out[name] = build_dataset(name, spec, cache[spec.source], config.length, config.crop_delayed_tail, config.fps,
                                  config.joint_timing)
    return out


def summarize(datasets: dict[str, SequenceDataset]) -> dict[str, Any]:
    """Counts and lengths per dataset (``summary.json``)."""
    summary = {}
    for name, ds in datasets.items():
        real = ds.mask.sum(axis=1)
        summary[name] = {
            "file": f"{name}.npz",
            "source": ds.meta["config"]["source"],
            "sources": len(ds.meta["sources"]),
            "speed_ratios": ds.meta["config"]["speed_ratios"],
            "delay_steps": ds.meta["config"]["delay_steps"],
            "sequences": len(ds),
            "length": ds.length,
            "frames": int(ds.frames.shape[0]),
            "real_steps": {"min": int(real.min()), "max": int(real.max())},
            "cropped_sequences": int(sum(1 for c in ds.meta["cropped_steps"] if c > 0)),
        }
    return {"datasets": summary}


def write_datasets(datasets: dict[str, SequenceDataset], output_dir: str | Path) -> dict[str, Any]:
    """Write ``<name>.npz`` for each dataset and ``summary.json``; return the summary."""
    output_dir = Path(output_dir)
    for ds in datasets.values():
        ds.validate(f"dataset {ds.name}")
    for name, ds in datasets.items():
        save_dataset(output_dir / f"{name}.npz", ds)
    summary = summarize(datasets)
    write_json(output_dir / "summary.json", summary)
    return summary
