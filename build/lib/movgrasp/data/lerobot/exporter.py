"""Raw teaching logs or an augmented dataset -> a LeRobot dataset (:func:`export_lerobot`).

One episode per raw log or per augmented sequence (its real steps), written by LeRobot's
own writer, with ``meta/movgrasp.json`` beside LeRobot's metadata: the package docstring
(:mod:`movgrasp.data.lerobot`) lists the features.
"""

from __future__ import annotations

import os
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from movgrasp.data.episode import JOINT_DIM, episode_image_shape, list_episodes, read_episode
from movgrasp.data.lerobot.api import (
    ACTION_KEY,
    AUGMENTATION_KEY,
    AUGMENTATION_NAMES,
    CAMERA_KEY,
    JOINT_NAMES,
    SIDECAR,
    SIDECAR_FORMAT,
    STATE_KEY,
    _check_out,
    _quiet,
    _video_backend,
    lerobot_api,
)
from movgrasp.errors import ConfigError, DataFormatError
from movgrasp.io import atomic_dir, write_json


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
