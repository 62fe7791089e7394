"""LeRobot's dataset code, imported on first use, and what import and export share.

:func:`lerobot_api` imports ``LeRobotDataset`` of the ``lerobot-dataset`` package (the
``lerobot`` extra), with a minimal torchvision stand-in while torchvision is not
installed; the feature names of an exported dataset, the side file's name and format,
and the helpers both directions use (quiet logging, one-line errors, the output check)
live here too. The mapping itself is in :mod:`movgrasp.data.lerobot`.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import sys
import types
import warnings
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from movgrasp.errors import DataFormatError
from movgrasp.extras import INSTALL, MissingExtraError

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
#: ``meta.version`` of the raw logs the importer writes (the teach stage's log format).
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


# --------------------------------------------------------------------------- shared by import and export


def _check_out(out_dir: Path, force: bool) -> None:
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())) and not force:
        raise DataFormatError(f"{out_dir}: exists and is not empty; choose another --out or pass --force to replace it")
