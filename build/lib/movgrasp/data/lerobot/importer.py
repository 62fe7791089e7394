"""LeRobot dataset -> raw teaching logs, one per episode (:func:`import_lerobot`).

The mapping of features to raw-log keys (:class:`ImportConfig`), resampling to the logs'
rate without interpolation, and the restore of logs this package exported: the package
docstring (:mod:`movgrasp.data.lerobot`) has the table.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from movgrasp.data.episode import JOINT_DIM, Episode, write_episode
from movgrasp.data.lerobot.api import (
    ACTION_KEY,
    AUGMENTATION_KEY,
    CAMERA_KEY,
    LOG_VERSION,
    SIDECAR,
    SIDECAR_FORMAT,
    STATE_KEY,
    VIDEO_BLOCK,
    _check_out,
    _one_line,
    _quiet,
    _video_backend,
    lerobot_api,
)
from movgrasp.errors import ConfigError, DataFormatError, MovgraspError
from movgrasp.io import atomic_dir
from movgrasp.vocabulary import IMAGE_SHAPE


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
