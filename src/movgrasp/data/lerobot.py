"""LeRobot datasets in and out: raw teaching logs and augmented datasets as LeRobotDataset v3.0.

Reading and writing go through LeRobot's own dataset code (``LeRobotDataset`` of the
``lerobot-dataset`` package, LeRobot 0.4.4's ``lerobot.datasets`` as a standalone
package; ``pip install -e .[lerobot]``, see :mod:`movgrasp.extras`), imported on first use.
The file layout is LeRobot's; this module only maps features.

**import** (:func:`import_lerobot`): each episode of a LeRobot dataset becomes one raw
teaching log (:mod:`movgrasp.data.episode`), which ``augment`` then reads like any other:

=====================  ==========================================  ===========================
raw log key            from the LeRobot dataset                     option (:class:`ImportConfig`)
=====================  ==========================================  ===========================
``images``             one camera (image or video feature), resized  ``camera_key``, ``image_size``
                       to 64x128 (cv2 INTER_AREA, aspect not kept)
``joints``             5 entries of the state vector                 ``state_key``, ``state_index``
``commands``           5 entries of the action vector                ``action_key``, ``action_index``
``timestamps``         the episode's ``timestamp`` of each kept frame ``fps``
``meta``               ``source: lerobot``, ``fps`` and a ``lerobot``
                       entry naming the dataset, episode, task and keys
=====================  ==========================================  ===========================

Frames are never interpolated: a dataset recorded faster than ``fps`` (10 Hz) keeps, for
each output time k / fps, the frame nearest in time (30 Hz keeps every third); a slower
one is refused (frames cannot be made up). Values are copied as they are (the raw logs'
units are rad for j1..j4 and m for the gripper: pick entries that are). ``steps`` cuts
every episode to one length, which ``augment`` needs.

**export** (:func:`export_lerobot`): a folder of raw logs (one episode each) or an
augmented dataset (``data/datasets/<name>.npz``: one episode per sequence, its real
steps, without the end padding) becomes a LeRobot dataset with the features
``observation.image`` (64x128x3; PNG in the parquet files, lossless, or with
``video`` an mp4 per chunk), ``observation.state`` and ``action`` (float32 [5]: j1..j4,
gripper) and ``augmentation`` (float32 [2]: ``speed_ratio``, ``delay_steps``, the same on
every frame of an episode; 1, 0 for a raw log). ``meta/movgrasp.json`` beside LeRobot's
metadata lists each episode's source file, speed ratio, delay and the log's own
``meta`` (and, for raw logs, its exact timestamps), so that importing an exported raw
set gives back the same files: names, meta, timestamps and arrays bit for bit (frames
too, unless stored as video).

    python -m movgrasp.data.lerobot import <dataset root | hub repo id> --out data/raw/lerobot
    python -m movgrasp.data.lerobot export data/raw/slow --out exports/slow
    python -m movgrasp.data.lerobot export data/datasets/proposed.npz --out exports/proposed

Bad input (a missing camera, state or action key, a vector whose entries do not give 5
joints, a dataset slower than ``fps``, episodes shorter than ``steps``, an existing
output folder) stops with one line naming the key or file, exit status 2, and nothing
written: outputs are built in a temporary folder and renamed into place.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import logging
import math
import os
import re
import sys
import types
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from movgrasp.data.episode import JOINT_DIM, Episode, list_episodes, read_episode, episode_image_shape, write_episode
from movgrasp.errors import ConfigError, DataFormatError, MovgraspError
from movgrasp.extras import INSTALL, MissingExtraError
from movgrasp.io import atomic_dir, write_json
from movgrasp.vocabulary import IMAGE_SHAPE

#: Feature names of an exported dataset (LeRobot's conventions for one camera and a state).
CAMERA_KEY = "observation.image"
STATE_KEY = "observation.state"
ACTION_KEY = "action"
AUGMENTATION_KEY = "augmentation"
JOINT_NAMES = ("j1", "j2", "j3", "j4", "gripper")
AUGMENTATION_NAMES = ("speed_ratio", "delay_steps")
#: The side file with what LeRobot's metadata has no place for (per episode: source, ratio, delay, meta).
SIDECAR = Path("meta") / "movgrasp.json"
SIDECAR_FORMAT = 1
#: ``meta.version`` of the raw logs this module writes (the teach stage's log format).
LOG_VERSION = 1
#: Frames decoded from a video per call (bounds memory for large camera images).
VIDEO_BLOCK = 64


# --------------------------------------------------------------------------- LeRobot's code


class _VideoReader:
    """``torchvision.io.VideoReader`` (pyav backend) as LeRobot's decoder uses it: seek, then iterate.

    Yields ``{"data": uint8 [3, H, W] tensor, "pts": seconds}`` per frame from the last key
    frame before the seek time on (torchvision 0.18's behaviour with ``keyframes_only``).
    """

    def __init__(self, path: str, stream: str = "video") -> None:
        import av

        self.container = av.open(str(path))
        self._stream = self.container.streams.video[0]

    def seek(self, time_s: float, keyframes_only: bool = True) -> "_VideoReader":
        self.container.seek(max(int(time_s / self._stream.time_base), 0), stream=self._stream, backward=True)
        return self

    def __iter__(self) -> Iterator[dict[str, Any]]:
        import torch

        for frame in self.container.decode(self._stream):
            rgb = frame.to_ndarray(format="rgb24")  # uint8 [H, W, 3]
            yield {"data": torch.from_numpy(rgb).permute(2, 0, 1), "pts": float(frame.pts * self._stream.time_base)}


class _ToTensor:
    """``torchvision.transforms.ToTensor`` for the uint8 RGB images LeRobot stores: [H, W, 3] -> float [3, H, W] / 255."""

    def __call__(self, picture: Any) -> Any:
        import torch

        array = np.asarray(picture)
        if array.ndim == 2:
            array = array[:, :, None]
        return torch.from_numpy(np.ascontiguousarray(array.transpose(2, 0, 1))).float().div(255.0)


@contextlib.contextmanager
def _torchvision_stand_in() -> Iterator[None]:
    """Let LeRobot's dataset modules import while torchvision is not installed.

    Why: PyPI carries only CUDA builds of torchvision for torch 2.13.0, and they do not
    load beside the CPU build this project pins. LeRobot's dataset code uses three
    torchvision names: ``transforms.ToTensor`` (image features), ``set_video_backend``
    and ``io.VideoReader`` (its pyav video decoder); this puts minimal modules with those
    names in ``sys.modules`` while LeRobot's modules import (they keep their references)
    and removes them afterwards, so nothing else sees them.
    """
    root = types.ModuleType("torchvision")
    transforms = types.ModuleType("torchvision.transforms")
    io = types.ModuleType("torchvision.io")
    transforms.ToTensor = _ToTensor
    io.VideoReader = _VideoReader
    root.transforms, root.io = transforms, io
    root.set_video_backend = lambda backend: None
    names = {"torchvision": root, "torchvision.transforms": transforms, "torchvision.io": io}
    sys.modules.update(names)
    try:
        yield
    finally:
        for name in names:
            sys.modules.pop(name, None)


@functools.cache
def lerobot_api() -> types.SimpleNamespace:
    """LeRobot's dataset classes, imported on first use; :class:`MissingExtraError` without the extra."""
    # LeRobot turns `datasets`' progress bars back on after each step it silences; this variable wins.
    os.environ.setdefault("HF_DATASETS_DISABLE_PROGRESS_BARS", "1")
    try:
        import datasets  # before the stand-in: `datasets` probes for torchvision when it is imported
        import ledataset.datasets  # noqa: F401
    except ModuleNotFoundError as exc:
        raise MissingExtraError(
            f"LeRobot datasets need the 'lerobot' extra ({exc.name} is not installed): {INSTALL['lerobot']}"
        ) from None
    try:
        import torchvision  # noqa: F401
        stand_in = contextlib.nullcontext()
    except ModuleNotFoundError:
        stand_in = _torchvision_stand_in()
    except Exception as exc:  # a torchvision build for another torch (e.g. CUDA beside the CPU torch)
        import torch

        raise MissingExtraError(
            f"torchvision is installed but does not load beside torch {torch.__version__} "
            f"({type(exc).__name__}: {' '.join(str(exc).split())[:120]}); uninstall it (pip uninstall torchvision): "
            "LeRobot's dataset code then runs with this module's stand-in"
        ) from None
    with stand_in:
        from ledataset.datasets.backward_compatibility import CompatibilityError
        from ledataset.datasets.lerobot_dataset import CODEBASE_VERSION, LeRobotDataset
    datasets.disable_progress_bars()
    return types.SimpleNamespace(LeRobotDataset=LeRobotDataset, CompatibilityError=CompatibilityError,
                                 codebase_version=CODEBASE_VERSION)


def _video_backend() -> str:
    import importlib.util

    return "torchcodec" if importlib.util.find_spec("torchcodec") else "pyav"


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Hold back LeRobot's and `datasets`' INFO/WARNING log lines (progress chatter) while they run,
    and the warning `datasets` gives each time LeRobot tries to turn its progress bars back on."""
    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Cannot enable progress bars", category=UserWarning)
            yield
    finally:
        root.setLevel(level)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:300]}" if text else type(exc).__name__


# --------------------------------------------------------------------------- import


@dataclass(frozen=True)
class ImportConfig:
    """How a LeRobot dataset's features map to raw-log keys (``python -m movgrasp.data.lerobot import``)."""

    #: The camera feature (image or video); ``None`` takes the dataset's only camera.
    camera_key: str | None = None
    #: The vector read as ``joints`` and the 5 of its entries taken (index or name); ``None``: all, if 5.
    state_key: str = "observation.state"
    state_index: tuple[int | str, ...] | None = None
    #: The vector read as ``commands`` and the 5 of its entries taken; ``None``: all, if 5.
    action_key: str = "action"
    action_index: tuple[int | str, ...] | None = None
    #: Height and width of the logs' frames (the twin's camera and the models read 64x128).
    image_size: tuple[int, int] = IMAGE_SHAPE[:2]
    #: Control rate of the logs [Hz]; a faster dataset keeps the frame nearest each 1/fps step.
    fps: float = 10.0
    #: Episode indices to import; ``None``: all.
    episodes: tuple[int, ...] | None = None
    #: Cut every episode to its first ``steps`` steps (``augment`` needs logs of one length).
    steps: int | None = None
    #: Log file names: ``<prefix>_<episode index:04d>.npz``.
    prefix: str = "lerobot"
    #: For a dataset this module exported from raw logs, imported without changes: restore
    #: the logs' own file names, meta and timestamps from ``meta/movgrasp.json``.
    restore: bool = True

    def validate(self) -> "ImportConfig":
        h, w = self.image_size
        for name, value in (("image_size height", h), ("image_size width", w)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"lerobot import: {name} must be an integer >= 1, got {value!r}")
        if isinstance(self.fps, bool) or not isinstance(self.fps, (int, float)) or not math.isfinite(self.fps) or self.fps <= 0:
            raise ConfigError(f"lerobot import: fps must be a positive number [Hz], got {self.fps!r}")
        if self.steps is not None and (isinstance(self.steps, bool) or not isinstance(self.steps, int) or self.steps < 2):
            raise ConfigError(f"lerobot import: steps must be an integer >= 2, got {self.steps!r}")
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", self.prefix):
            raise ConfigError(f"lerobot import: prefix {self.prefix!r} must be a plain file-name stem")
        return self


def open_lerobot(source: str | Path) -> tuple[Any, str]:
    """Open a LeRobot dataset from a local root (a folder with ``meta/info.json``) or a hub repo id.

    Returns ``(dataset, where)``; ``where`` names it in errors. A repo id is fetched by
    LeRobot into its cache (``HF_LEROBOT_HOME``); with ``HF_HUB_OFFLINE=1`` only a cached one opens.
    """
    api = lerobot_api()
    path = Path(source)
    where = str(source)
    if path.exists():
        if not (path / "meta" / "info.json").is_file():
            raise DataFormatError(f"{where}: not a LeRobot dataset (no meta/info.json)")
        repo_id, root = f"local/{path.resolve().name}", path
    elif re.fullmatch(r"[\w.-]+/[\w.-]+", str(source)):
        repo_id, root = str(source), None
    else:
        raise DataFormatError(f"{where}: no such folder, and not a hub repo id (owner/name)")
    try:
        with _quiet():
            dataset = api.LeRobotDataset(repo_id, root=root, video_backend=_video_backend())
    except api.CompatibilityError as exc:
        raise DataFormatError(f"{where}: {_one_line(exc)}") from None
    except MovgraspError:
        raise
    except Exception as exc:  # hub, network or file errors from LeRobot and `datasets`
        raise DataFormatError(f"{where}: cannot open the LeRobot dataset ({_one_line(exc)})") from None
    return dataset, where


def _names(feature: dict) -> list[str] | None:
    names = feature.get("names")
    if isinstance(names, dict):  # older layouts: {"motors": [...]}
        names = next(iter(names.values()), None) if len(names) == 1 else None
    return [str(n) for n in names] if isinstance(names, (list, tuple)) else None


def select_entries(features: dict, key: str, index: Sequence[int | str] | None, role: str, where: str) -> np.ndarray:
    """The 5 entries of vector feature ``key`` read as ``role`` (joints or commands); errors name the key."""
    option = f"--{'state' if role == 'joints' else 'action'}-index"
    feature = features.get(key)
    if feature is None:
        vectors = sorted(k for k, f in features.items() if f.get("dtype") not in ("image", "video", "string")
                         and len(f.get("shape", ())) == 1 and f.get("shape", (0,))[0] > 1)
        raise DataFormatError(f"{where}: key '{key}' (read as {role}) is not in the dataset (vector features: {', '.join(vectors) or 'none'})")
    shape = tuple(feature.get("shape", ()))
    if feature.get("dtype") in ("image", "video", "string", "bool") or len(shape) != 1:
        raise DataFormatError(f"{where}: key '{key}' is {feature.get('dtype')} {list(shape)}; {role} must come from a 1-D numeric vector")
    n, names = shape[0], _names(feature)
    listing = f" ({', '.join(names)})" if names else ""
    if index is None:
        if n != JOINT_DIM:
            raise DataFormatError(
                f"{where}: key '{key}' has {n} entries{listing}; a raw log holds {JOINT_DIM} {role} "
                f"(j1..j4, gripper): pick them with {option}, e.g. {','.join(map(str, [*range(4), n - 1]))}"
            )
        return np.arange(JOINT_DIM)
    picked = []
    for entry in index:
        if isinstance(entry, str) and not entry.lstrip("-").isdigit():
            if not names or entry not in names:
                raise DataFormatError(f"{where}: key '{key}' has no entry named {entry!r}{listing} ({option})")
            picked.append(names.index(entry))
            continue
        i = int(entry)
        if not 0 <= i < n:
            raise DataFormatError(f"{where}: key '{key}' has {n} entries{listing}; index {i} is out of range ({option})")
        picked.append(i)
    if len(picked) != JOINT_DIM:
        raise DataFormatError(
            f"{where}: key '{key}': {option} picks {len(picked)} entries; a raw log holds {JOINT_DIM} {role} (j1..j4, gripper)"
        )
    return np.asarray(picked)


def check_fps(source_fps: float, fps: float, where: str) -> None:
    """Refuse a dataset recorded slower than the logs' rate: frames cannot be made up."""
    if source_fps < fps - 1e-9:
        raise DataFormatError(
            f"{where}: meta/info.json 'fps' is {source_fps:g} Hz, below the raw logs' {fps:g} Hz: "
            "frames cannot be made up (only down-sampling; import with --fps <= the dataset's)"
        )


def resample_steps(timestamps: np.ndarray, source_fps: float, fps: float, where: str) -> np.ndarray:
    """Rows of an episode recorded at ``source_fps`` played on the ``fps`` grid (no interpolation).

    For each t_k = k / fps up to the episode's last timestamp, the row whose timestamp is
    nearest. Equal rates keep every row. Refuses ``source_fps < fps`` and gaps longer than
    one source frame (naming ``where``).
    """
    ts = np.asarray(timestamps, dtype=np.float64)
    ts = ts - ts[0]
    check_fps(source_fps, fps, where)
    if abs(source_fps - fps) <= 1e-9:
        return np.arange(len(ts))
    count = int(math.floor(ts[-1] * fps + 1e-6)) + 1
    grid = np.arange(count, dtype=np.float64) / fps
    upper = np.clip(np.searchsorted(ts, grid), 0, len(ts) - 1)
    lower = np.clip(upper - 1, 0, len(ts) - 1)
    rows = np.where(np.abs(ts[lower] - grid) <= np.abs(ts[upper] - grid), lower, upper)
    gap = np.abs(ts[rows] - grid)
    if gap.max() > 1.0 / source_fps + 1e-6:
        k = int(gap.argmax())
        raise DataFormatError(
            f"{where}: key 'timestamp' has no frame within {1.0 / source_fps:.3f} s of t = {grid[k]:.3f} s "
            f"(nearest {ts[rows[k]]:.3f} s); cannot be resampled to {fps:g} Hz"
        )
    return rows


def _to_uint8_hwc(frames: Any) -> np.ndarray:
    """LeRobot's float [N, C, H, W] frames in [0, 1] -> uint8 [N, H, W, C] (exact for 8-bit sources)."""
    array = np.asarray(frames.numpy() if hasattr(frames, "numpy") else frames, dtype=np.float32)
    return np.clip(np.rint(array * 255.0), 0, 255).astype(np.uint8).transpose(0, 2, 3, 1)


def _resize(images: np.ndarray, size: tuple[int, int], key: str, where: str) -> np.ndarray:
    if images.ndim != 4 or images.shape[-1] != 3:
        raise DataFormatError(f"{where}: key '{key}' gives frames of shape {list(images.shape[1:])}; RGB [H, W, 3] is needed")
    if tuple(images.shape[1:3]) == tuple(size):
        return images
    import cv2

    h, w = size
    return np.stack([cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA) for im in images])


def _camera_key(dataset: Any, key: str | None, where: str) -> str:
    cameras = list(dataset.meta.camera_keys)
    if key is None:
        if len(cameras) == 1:
            return cameras[0]
        if not cameras:
            raise DataFormatError(f"{where}: the dataset has no camera (image or video) feature")
        raise DataFormatError(f"{where}: the dataset has {len(cameras)} cameras ({', '.join(cameras)}); pick one with --camera-key")
    if key not in cameras:
        raise DataFormatError(f"{where}: camera key '{key}' is not in the dataset (cameras: {', '.join(cameras) or 'none'})")
    return key


def _frames(dataset: Any, key: str, episode: int, rows: dict, picked: np.ndarray, where: str) -> np.ndarray:
    """uint8 [n, H, W, 3] frames of camera ``key`` at the picked rows of one episode."""
    if key in dataset.meta.video_keys:
        times = [float(t) for t in np.asarray(rows["timestamp"], dtype=np.float64)[picked]]
        blocks = []
        try:
            with _quiet():
                for start in range(0, len(times), VIDEO_BLOCK):
                    decoded = dataset._query_videos({key: times[start : start + VIDEO_BLOCK]}, episode)[key]
                    blocks.append(_to_uint8_hwc(decoded.reshape(-1, *decoded.shape[-3:])))
        except Exception as exc:  # decoder or file errors from LeRobot's video code
            raise DataFormatError(f"{where}: key '{key}' (video) of episode {episode} cannot be decoded ({_one_line(exc)})") from None
        return np.concatenate(blocks)
    column = rows[key]
    return _to_uint8_hwc(np.stack([np.asarray(column[int(i)]) for i in picked]))


def _sidecar(root: Path) -> dict | None:
    path = root / SIDECAR
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise DataFormatError(f"{path}: unreadable ({_one_line(exc)})") from None
    if not isinstance(data, dict) or data.get("format") != SIDECAR_FORMAT or not isinstance(data.get("episodes"), list):
        raise DataFormatError(f"{path}: not a movgrasp side file of format {SIDECAR_FORMAT}")
    return data


def import_lerobot(source: str | Path, out_dir: str | Path, cfg: ImportConfig = ImportConfig(), force: bool = False) -> list[Path]:
    """Write one raw teaching log per episode of LeRobot dataset ``source`` into ``out_dir``; return the files.

    Every episode is converted and validated before ``out_dir`` appears (it is built in a
    temporary folder beside it); an existing non-empty ``out_dir`` is refused unless ``force``.
    """
    cfg.validate()
    out_dir = Path(out_dir)
    _check_out(out_dir, force)
    dataset, where = open_lerobot(source)
    features = dataset.meta.features
    source_fps = float(dataset.meta.fps)
    camera = _camera_key(dataset, cfg.camera_key, where)
    state_rows = select_entries(features, cfg.state_key, cfg.state_index, "joints", where)
    action_rows = select_entries(features, cfg.action_key, cfg.action_index, "commands", where)
    check_fps(source_fps, float(cfg.fps), where)
    total = int(dataset.meta.total_episodes)
    episodes = list(range(total)) if cfg.episodes is None else [int(e) for e in cfg.episodes]
    for e in episodes:
        if not 0 <= e < total:
            raise DataFormatError(f"{where}: episode {e} does not exist (the dataset has {total}: 0..{total - 1})")
    side = _sidecar(Path(dataset.root)) if cfg.restore else None
    identity = (
        side is not None and side.get("kind") == "raw" and camera == CAMERA_KEY and cfg.state_key == STATE_KEY
        and cfg.action_key == ACTION_KEY and cfg.state_index is None and cfg.action_index is None
        and abs(source_fps - cfg.fps) <= 1e-9 and tuple(features[camera]["shape"][:2]) == tuple(cfg.image_size)
    )
    restored = {int(entry["episode_index"]): entry for entry in side["episodes"]} if identity else {}
    image_shape = (*cfg.image_size, 3)
    written = []
    with atomic_dir(out_dir) as tmp:
        for e in episodes:
            ep_where = f"{where} episode {e}"
            info = dataset.meta.episodes[e]
            start, stop = int(info["dataset_from_index"]), int(info["dataset_to_index"])
            with _quiet():
                rows = dataset.hf_dataset[start:stop]
            timestamps = np.asarray([float(t) for t in rows["timestamp"]], dtype=np.float64)
            picked = resample_steps(timestamps, source_fps, float(cfg.fps), ep_where)
            if cfg.steps is not None:
                if len(picked) < cfg.steps:
                    raise DataFormatError(f"{ep_where}: {len(picked)} steps at {cfg.fps:g} Hz, fewer than --steps {cfg.steps}")
                picked = picked[: cfg.steps]
            joints = np.stack([np.asarray(rows[cfg.state_key][int(i)]) for i in picked])[:, state_rows].astype(np.float32)
            commands = np.stack([np.asarray(rows[cfg.action_key][int(i)]) for i in picked])[:, action_rows].astype(np.float32)
            images = _resize(_frames(dataset, camera, e, rows, picked, ep_where), cfg.image_size, camera, ep_where)
            entry = restored.get(e)
            if entry is not None and int(entry.get("steps", -1)) == len(picked) and cfg.steps is None:
                name, meta = str(entry["file"]), dict(entry["meta"])
                stamps = np.asarray(entry["timestamps"], dtype=np.float64)
            else:
                name = f"{cfg.prefix}_{e:04d}.npz"
                stamps = timestamps[picked] - timestamps[0]
                meta = _import_meta(dataset, where, e, info, camera, state_rows, action_rows, cfg, source_fps, stop - start)
                if AUGMENTATION_KEY in features and tuple(features[AUGMENTATION_KEY].get("shape", ())) == (2,):
                    ratio, delay = np.asarray(rows[AUGMENTATION_KEY][0], dtype=np.float64)
                    meta["speed_ratio"], meta["delay_steps"] = float(ratio), int(round(delay))
            episode = Episode(images=np.ascontiguousarray(images), joints=joints, commands=commands, timestamps=stamps, meta=meta)
            episode.validate(f"{ep_where} -> {name}", image_shape=image_shape)
            write_episode(tmp / name, episode)
            written.append(out_dir / name)
    return written


def _import_meta(dataset, where, e, info, camera, state_rows, action_rows, cfg: ImportConfig, source_fps, steps) -> dict:
    tasks = info.get("tasks")
    return {
        "source": "lerobot",
        "fps": float(cfg.fps),
        "version": LOG_VERSION,
        "lerobot": {
            "dataset": where,
            "repo_id": dataset.repo_id,
            "codebase_version": dataset.meta.info.get("codebase_version"),
            "robot_type": dataset.meta.robot_type,
            "episode_index": e,
            "tasks": [str(t) for t in tasks] if tasks is not None else [],
            "fps": source_fps,
            "steps": int(steps),
            "camera_key": camera,
            "image_shape": [int(n) for n in dataset.meta.features[camera]["shape"]],
            "state_key": cfg.state_key,
            "state_index": [int(i) for i in state_rows],
            "action_key": cfg.action_key,
            "action_index": [int(i) for i in action_rows],
        },
    }


# --------------------------------------------------------------------------- export


@dataclass(frozen=True)
class ExportConfig:
    """How raw logs or an augmented dataset are written as a LeRobot dataset (``... export``)."""

    #: The dataset's repo id (``owner/name``), stored in its metadata; nothing is uploaded.
    repo_id: str = "local/movgrasp"
    #: The language instruction of every frame (LeRobot's ``task``).
    task: str = "grasp the object on the moving conveyor"
    robot_type: str = "openmanipulator_x"
    #: Store frames as video (lossy, small) instead of PNG images in the parquet files (lossless).
    video: bool = False
    #: Video codec when ``video``: h264, hevc or libsvtav1. Not LeRobot's default libsvtav1:
    #: the SVT-AV1 4.x in PyAV's wheels, at the fast preset LeRobot asks for, repeats
    #: every other frame of 64x128 videos (tests/data/test_lerobot.py checks h264's frames).
    vcodec: str = "h264"

    def validate(self) -> "ExportConfig":
        if not re.fullmatch(r"[\w.-]+/[\w.-]+", self.repo_id):
            raise ConfigError(f"lerobot export: repo id {self.repo_id!r} must look like owner/name")
        if self.vcodec not in ("libsvtav1", "h264", "hevc"):
            raise ConfigError(f"lerobot export: vcodec {self.vcodec!r} (allowed: libsvtav1, h264, hevc)")
        if not self.task.strip():
            raise ConfigError("lerobot export: task must be a non-empty instruction")
        return self


@dataclass
class _Sequence:
    """One episode to write: its arrays and what the side file says about it."""

    images: np.ndarray
    joints: np.ndarray
    commands: np.ndarray
    speed_ratio: float
    delay_steps: int
    side: dict


def _raw_sequences(paths: Sequence[Path]) -> tuple[list[_Sequence], float, str]:
    sequences, fps, first = [], None, None
    for path in paths:
        episode = read_episode(path, image_shape=tuple(episode_image_shape(path)))
        shape = tuple(episode.images.shape[1:])
        got = float(episode.meta.get("fps", 10.0))
        if first is None:
            first, fps, first_shape = path, got, shape
        if shape != first_shape:
            raise DataFormatError(f"{path}: key 'images' has frames of {list(shape)} but {first} has {list(first_shape)}; one dataset has one image size")
        if abs(got - fps) > 1e-9:
            raise DataFormatError(f"{path}: meta.fps is {got:g} but {first} has {fps:g}; one dataset has one fps")
        sequences.append(_Sequence(episode.images, episode.joints, episode.commands, 1.0, 0, {
            "file": path.name, "steps": episode.length, "speed_ratio": 1.0, "delay_steps": 0,
            "timestamps": [float(t) for t in episode.timestamps], "meta": episode.meta,
        }))
    return sequences, float(fps), "raw"


def _dataset_sequences(path: Path) -> tuple[list[_Sequence], float, str, dict]:
    from movgrasp.data.dataset import load_dataset

    ds = load_dataset(path)
    sequences = []
    for i in range(len(ds)):
        real = ds.mask[i]
        source = ds.meta["sources"][int(ds.source[i])]
        sequences.append(_Sequence(
            ds.frames[ds.frame_index[i][real]], ds.joints[i][real], ds.commands[i][real],
            float(ds.speed_ratio[i]), int(ds.delay_steps[i]),
            {"sequence": i, "source_file": source["file"], "steps": int(real.sum()),
             "speed_ratio": float(ds.speed_ratio[i]), "delay_steps": int(ds.delay_steps[i]),
             "cropped_steps": int(ds.meta["cropped_steps"][i]), "meta": source["meta"]},
        ))
    info = {key: ds.meta[key] for key in ("name", "fps", "length", "config", "format")}
    return sequences, float(ds.fps), "dataset", info


def _sources(source: Path) -> tuple[list[_Sequence], float, str, dict]:
    if source.is_dir():
        files = list_episodes(source)
        if not files:
            raise DataFormatError(f"{source}: no raw logs (*.npz) to export")
        return (*_raw_sequences(files), {})
    if not source.is_file():
        raise DataFormatError(f"{source}: no such file or folder")
    try:
        with zipfile.ZipFile(source) as archive:
            is_dataset = "frame_index.npy" in archive.namelist()
    except (zipfile.BadZipFile, OSError) as exc:
        raise DataFormatError(f"{source}: not an .npz archive ({exc})") from None
    return _dataset_sequences(source) if is_dataset else (*_raw_sequences([source]), {})


def lerobot_features(image_shape: tuple[int, int, int], video: bool) -> dict[str, dict]:
    """The features of an exported dataset (LeRobot's feature dictionary)."""
    vector = {"dtype": "float32", "shape": (JOINT_DIM,), "names": list(JOINT_NAMES)}
    return {
        CAMERA_KEY: {"dtype": "video" if video else "image", "shape": tuple(image_shape), "names": ["height", "width", "channels"]},
        STATE_KEY: dict(vector),
        ACTION_KEY: dict(vector),
        AUGMENTATION_KEY: {"dtype": "float32", "shape": (len(AUGMENTATION_NAMES),), "names": list(AUGMENTATION_NAMES)},
    }


def export_lerobot(source: str | Path, out_dir: str | Path, cfg: ExportConfig = ExportConfig(), force: bool = False) -> Path:
    """Write raw logs (a folder or one file) or an augmented dataset (``.npz``) as a LeRobot dataset at ``out_dir``.

    The dataset is written by LeRobot's ``LeRobotDataset.create`` / ``add_frame`` /
    ``save_episode`` / ``finalize`` in a temporary folder, then renamed to ``out_dir``.
    """
    cfg.validate()
    source, out_dir = Path(source), Path(out_dir)
    _check_out(out_dir, force)
    sequences, fps, kind, dataset_info = _sources(source)
    if abs(fps - round(fps)) > 1e-9 or round(fps) < 1:
        raise DataFormatError(f"{source}: fps {fps:g} is not a whole number of Hz, which LeRobot's meta/info.json needs")
    api = lerobot_api()
    image_shape = tuple(sequences[0].images.shape[1:])
    with atomic_dir(out_dir) as tmp:
        root = tmp / "dataset"
        with _quiet():
            dataset = api.LeRobotDataset.create(
                cfg.repo_id, fps=int(round(fps)), features=lerobot_features(image_shape, cfg.video), root=root,
                robot_type=cfg.robot_type, use_videos=cfg.video, video_backend=_video_backend(), vcodec=cfg.vcodec,
            )
            try:
                for seq in sequences:
                    augmentation = np.array([seq.speed_ratio, seq.delay_steps], dtype=np.float32)
                    for t in range(len(seq.images)):
                        dataset.add_frame({
                            CAMERA_KEY: np.ascontiguousarray(seq.images[t]),
                            STATE_KEY: np.asarray(seq.joints[t], dtype=np.float32),
                            ACTION_KEY: np.asarray(seq.commands[t], dtype=np.float32),
                            AUGMENTATION_KEY: augmentation,
                            "task": cfg.task,
                        })
                    dataset.save_episode(parallel_encoding=False)
            finally:
                dataset.finalize()
        images_dir = root / "images"
        if images_dir.is_dir() and not any(p.is_file() for p in images_dir.rglob("*")):
            import shutil

            shutil.rmtree(images_dir)  # LeRobot's emptied temporary PNG folder
        write_json(root / SIDECAR, {
            "format": SIDECAR_FORMAT,
            "kind": kind,
            "source": str(source),
            "dataset": dataset_info,
            "episodes": [{"episode_index": i, **seq.side} for i, seq in enumerate(sequences)],
        })
        for child in root.iterdir():
            os.replace(child, tmp / child.name)
        root.rmdir()
    return out_dir


def _check_out(out_dir: Path, force: bool) -> None:
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())) and not force:
        raise DataFormatError(f"{out_dir}: exists and is not empty; choose another --out or pass --force to replace it")


# --------------------------------------------------------------------------- command line


def _index_list(text: str) -> tuple[int | str, ...]:
    return tuple(int(t) if t.strip().lstrip("-").isdigit() else t.strip() for t in text.split(",") if t.strip())


def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected integers separated by commas, e.g. 0,2,5") from None


def _size(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match:
        raise argparse.ArgumentTypeError(f"{text!r}: expected HEIGHTxWIDTH, e.g. 64x128")
    return int(match.group(1)), int(match.group(2))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m movgrasp.data.lerobot", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    imp = sub.add_parser("import", help="LeRobot dataset -> raw teaching logs (one per episode)")
    imp.add_argument("source", help="a LeRobot dataset root (folder with meta/info.json) or a hub repo id")
    imp.add_argument("--out", required=True, type=Path, help="folder for the raw logs (e.g. data/raw/lerobot)")
    defaults = ImportConfig()
    imp.add_argument("--camera-key", default=defaults.camera_key, help="camera feature (default: the only one)")
    imp.add_argument("--state-key", default=defaults.state_key, help=f"vector read as joints (default {defaults.state_key})")
    imp.add_argument("--state-index", type=_index_list, default=None, help="5 entries of it, by index or name: 0,1,2,3,5")
    imp.add_argument("--action-key", default=defaults.action_key, help=f"vector read as commands (default {defaults.action_key})")
    imp.add_argument("--action-index", type=_index_list, default=None, help="5 entries of it, by index or name")
    imp.add_argument("--image-size", type=_size, default=defaults.image_size, help="HEIGHTxWIDTH of the logs' frames (64x128)")
    imp.add_argument("--fps", type=float, default=defaults.fps, help=f"control rate of the logs [Hz] (default {defaults.fps:g})")
    imp.add_argument("--episodes", type=_int_list, default=None, help="episode indices to import (default: all)")
    imp.add_argument("--steps", type=int, default=None, help="cut every episode to this many steps (augment needs one length)")
    imp.add_argument("--prefix", default=defaults.prefix, help="log names: <prefix>_<episode>.npz")
    imp.add_argument("--no-restore", action="store_true", help="never restore names/meta of logs this tool exported")
    imp.add_argument("--force", action="store_true", help="replace a non-empty --out")
    exp = sub.add_parser("export", help="raw logs or an augmented dataset -> LeRobot dataset")
    exp.add_argument("source", type=Path, help="a folder of raw logs, one raw log, or data/datasets/<name>.npz")
    exp.add_argument("--out", required=True, type=Path, help="the LeRobot dataset root to write")
    edefaults = ExportConfig()
    exp.add_argument("--repo-id", default=edefaults.repo_id, help=f"repo id in the metadata (default {edefaults.repo_id})")
    exp.add_argument("--task", default=edefaults.task, help="the task instruction of every frame")
    exp.add_argument("--robot-type", default=edefaults.robot_type)
    exp.add_argument("--video", action="store_true", help="store frames as video (lossy) instead of PNG (lossless)")
    exp.add_argument("--vcodec", default=edefaults.vcodec, help="video codec with --video: libsvtav1 | h264 | hevc")
    exp.add_argument("--force", action="store_true", help="replace a non-empty --out")
    args = parser.parse_args(argv)
    try:
        if args.command == "import":
            cfg = ImportConfig(
                camera_key=args.camera_key, state_key=args.state_key, state_index=args.state_index,
                action_key=args.action_key, action_index=args.action_index, image_size=args.image_size, fps=args.fps,
                episodes=args.episodes, steps=args.steps,
                prefix=args.prefix, restore=not args.no_restore,
            )
            files = import_lerobot(args.source, args.out, cfg, force=args.force)
            print(f"lerobot import: {len(files)} raw logs in {args.out}")
        else:
            cfg = ExportConfig(repo_id=args.repo_id, task=args.task, robot_type=args.robot_type, video=args.video, vcodec=args.vcodec)
            export_lerobot(args.source, args.out, cfg, force=args.force)
            print(f"lerobot export: {args.source} -> {args.out}")
    except MovgraspError as exc:
        print(f"movgrasp lerobot: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
