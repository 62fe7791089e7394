"""The raw teaching log: one demonstration per ``.npz`` file (DESIGN.md, "Raw teaching log").

=============  ========  ===============  ==============================================
key            dtype     shape            meaning
=============  ========  ===============  ==============================================
``images``     uint8     [T, 64, 128, 3]  RGB camera frame read at control step t
``joints``     float32   [T, 5]           measured follower joints: j1..j4 [rad],
                                          gripper finger travel [m]
``commands``   float32   [T, 5]           command sent at step t and held for 0.1 s;
                                          the gripper entry is the open/close target [m]
``timestamps`` float64   [T]              seconds since the episode start (10 Hz)
``meta``       str (0-d) JSON object      source (sim|hardware), lane, belt profile,
                                          object, seed, operator, fps, version, ...
=============  ========  ===============  ==============================================

At step t the observation ``(images[t], joints[t])`` is read, then ``commands[t]`` is
sent. Files never hold pickles: ``np.load(path, allow_pickle=False)`` reads them.
"""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from movgrasp.errors import DataFormatError
from movgrasp.io import save_npz
from movgrasp.vocabulary import IMAGE_SHAPE, LANES

JOINT_DIM = 5
MIN_STEPS = 2
#: Longest episode a reader accepts (10 min at 10 Hz); checked from the file header,
#: before any array is allocated, so a corrupt or hostile file cannot exhaust memory.
MAX_STEPS = 6000

_KEYS = ("images", "joints", "commands", "timestamps", "meta")
# Vocabulary of the meta fields the stages read: lanes from movgrasp.vocabulary; copies of
# movgrasp.world.objects.OBJECTS and movgrasp.world.profiles.KINDS: importing any movgrasp.world
# module runs movgrasp/world/__init__.py, which imports MuJoCo and Gymnasium, and the data
# package stays free of them. tests/data/test_episode.py checks the copies against the twin.
META_OBJECTS = (
    "blue_container", "red_apple", "red_ball", "red_box", "red_cylinder", "red_cylinder_large", "silver_can",
)
META_PROFILE_KINDS = ("fixed", "step", "random", "piecewise")
_DTYPES = {
    "images": np.dtype(np.uint8),
    "joints": np.dtype(np.float32),
    "commands": np.dtype(np.float32),
    "timestamps": np.dtype(np.float64),
}


def check_dtypes(record: Any, dtypes: dict[str, np.dtype], where: str) -> None:
    """Each ``record.<key>`` must be a numpy array of ``dtypes[key]``; errors name ``where`` and the key."""
    for key, dtype in dtypes.items():
        value = getattr(record, key)
        if not isinstance(value, np.ndarray):
            raise DataFormatError(f"{where}: key '{key}' must be a numpy array, got {type(value).__name__}")
        if value.dtype != dtype:
            raise DataFormatError(f"{where}: key '{key}' has dtype {value.dtype}, expected {dtype}")


@dataclass
class Episode:
    """One teaching demonstration (or one recorded closed-loop trial)."""

    images: np.ndarray
    joints: np.ndarray
    commands: np.ndarray
    timestamps: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def length(self) -> int:
        return int(self.images.shape[0])

    def validate(self, where: str = "episode", image_shape: tuple[int, int, int] = IMAGE_SHAPE) -> "Episode":
        """Check dtypes, shapes, lengths and finiteness; raise :class:`DataFormatError`."""
        check_dtypes(self, _DTYPES, where)
        t = self.images.shape[0] if self.images.ndim else 0
        expected = {
            "images": (t, *image_shape),
            "joints": (t, JOINT_DIM),
            "commands": (t, JOINT_DIM),
            "timestamps": (t,),
        }
        if self.images.ndim != 4 or self.images.shape[1:] != tuple(image_shape):
            raise DataFormatError(
                f"{where}: key 'images' has shape {self.images.shape}, expected [T, {', '.join(map(str, image_shape))}]"
            )
        for key, shape in expected.items():
            value = getattr(self, key)
            if value.ndim != len(shape) or value.shape[1:] != shape[1:]:
                raise DataFormatError(f"{where}: key '{key}' has shape {value.shape}, expected {list(shape)}")
            if value.shape[0] != t:
                raise DataFormatError(f"{where}: key '{key}' has {value.shape[0]} steps but 'images' has {t}")
        if t < MIN_STEPS:
            raise DataFormatError(f"{where}: episode has {t} steps; at least {MIN_STEPS} are needed")
        if t > MAX_STEPS:
            raise DataFormatError(f"{where}: episode has {t} steps; at most {MAX_STEPS} are accepted")
        for key in ("joints", "commands", "timestamps"):
            if not np.isfinite(getattr(self, key)).all():
                raise DataFormatError(f"{where}: key '{key}' holds NaN or Inf")
        if np.any(np.diff(self.timestamps) <= 0):
            raise DataFormatError(f"{where}: key 'timestamps' is not strictly increasing")
        if not isinstance(self.meta, dict):
            raise DataFormatError(f"{where}: key 'meta' must be a JSON object")
        check_meta(self.meta, where)
        return self


def _positive_finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0


def check_meta(meta: dict[str, Any], where: str) -> None:
    """Check the meta fields the stages read, where present (hardware logs and minimal test
    logs leave some out; ``None`` counts as absent); raise a one-line :class:`DataFormatError`."""

    def bad(name: str, expected: str) -> DataFormatError:
        return DataFormatError(f"{where}: key 'meta' field '{name}' is {meta[name]!r}; expected {expected}")

    if meta.get("lane") is not None and meta["lane"] not in LANES:
        raise bad("lane", f"one of {', '.join(LANES)}")
    if meta.get("object") is not None and meta["object"] not in META_OBJECTS:
        raise bad("object", f"one of {', '.join(META_OBJECTS)}")
    for name in ("belt_rpm", "fps"):
        if meta.get(name) is not None and not _positive_finite(meta[name]):
            raise bad(name, "a finite number > 0")
    profile = meta.get("belt_profile")
    if profile is not None and not (isinstance(profile, dict) and profile.get("kind") in META_PROFILE_KINDS):
        raise bad("belt_profile", f"a mapping whose 'kind' is one of {', '.join(META_PROFILE_KINDS)}")


def write_episode(path: str | Path, episode: Episode) -> Path:
    """Validate ``episode`` and write it atomically to ``path`` (``.npz``)."""
    path = Path(path)
    episode.validate(str(path), image_shape=tuple(episode.images.shape[1:]) or IMAGE_SHAPE)
    try:
        meta = json.dumps(episode.meta, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise DataFormatError(f"{path}: key 'meta' is not JSON-serialisable: {exc}") from None
    save_npz(
        path,
        images=episode.images,
        joints=episode.joints,
        commands=episode.commands,
        timestamps=episode.timestamps,
        meta=np.array(meta),
    )
    return path


#: Deflate expands data at most about 1032-fold; a zip member claiming more is corrupt.
_MAX_DEFLATE_RATIO = 1032


def member_header(
    archive: zipfile.ZipFile, name: str, where: str, max_steps: int | None = None
) -> tuple[tuple[int, ...], np.dtype]:
    """Read an npy member's shape and dtype from its header without loading the data.

    Refuses a header that declares more data than the member stores (or than its
    compressed bytes can expand to), so a corrupt or hostile file is rejected before
    numpy allocates the array the header describes. ``max_steps`` bounds the first axis.
    """
    try:
        info = archive.getinfo(name)
        with archive.open(name) as fh:
            version = np.lib.format.read_magic(fh)
            reader = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
            if version not in reader:
                raise ValueError(f"unsupported npy version {version}")
            shape, _, dtype = reader[version](fh)
            header_bytes = fh.tell()
    except (KeyError, ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise DataFormatError(f"{where}: key '{name[:-4]}' is unreadable ({exc})") from None
    if max_steps is not None and len(shape) >= 1 and shape[0] > max_steps:
        raise DataFormatError(f"{where}: key '{name[:-4]}' has {shape[0]} steps; at most {max_steps} are accepted")
    declared = math.prod(int(n) for n in shape) * dtype.itemsize
    stored = info.file_size - header_bytes
    expandable = info.compress_size if info.compress_type == zipfile.ZIP_STORED else info.compress_size * _MAX_DEFLATE_RATIO
    if declared > stored or info.file_size > expandable + header_bytes:
        raise DataFormatError(
            f"{where}: key '{name[:-4]}' declares {list(shape)} {dtype} ({declared} bytes) but the file "
            f"holds {max(min(stored, expandable), 0)} bytes of it (truncated or corrupt); refused before loading"
        )
    return shape, dtype


def episode_image_shape(path: str | Path) -> tuple[int, ...]:
    """A raw log's frame shape [H, W, C] from its header, without loading it (logs of any camera size)."""
    try:
        with zipfile.ZipFile(path) as archive:
            shape, _ = member_header(archive, "images.npy", str(path))
    except (zipfile.BadZipFile, OSError) as exc:
        raise DataFormatError(f"{path}: not an .npz archive ({exc})") from None
    if len(shape) != 4:
        raise DataFormatError(f"{path}: key 'images' has shape {list(shape)}, expected [T, H, W, 3]")
    return tuple(int(n) for n in shape[1:])


def read_episode(path: str | Path, image_shape: tuple[int, int, int] = IMAGE_SHAPE) -> Episode:
    """Read and validate a raw teaching log; errors name the file and the key."""
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise DataFormatError(f"{where}: no such file")
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise DataFormatError(f"{where}: not an .npz archive ({exc})") from None
    with archive:
        names = set(archive.namelist())
        for key in _KEYS:
            if f"{key}.npy" not in names:
                raise DataFormatError(f"{where}: missing key '{key}' (expected keys: {', '.join(_KEYS)})")
        for key in _KEYS:
            shape, dtype = member_header(archive, f"{key}.npy", where, max_steps=None if key == "meta" else MAX_STEPS)
            if dtype.hasobject:
                raise DataFormatError(f"{where}: key '{key}' holds Python objects (pickle); refused")
            if key != "meta" and len(shape) >= 1 and shape[0] > MAX_STEPS:
                raise DataFormatError(f"{where}: key '{key}' has {shape[0]} steps; at most {MAX_STEPS} are accepted")
    arrays, meta = load_arrays_and_meta(path, _KEYS, where)
    episode = Episode(meta=meta, **arrays)
    return episode.validate(where, image_shape=image_shape)


def load_arrays_and_meta(path: Path, keys: tuple[str, ...], where: str) -> tuple[dict[str, np.ndarray], dict]:
    """Load ``keys`` of an npz without pickles; parse its 0-d JSON ``meta``; name file and key in errors.

    Callers check the member headers first (:func:`member_header`), so nothing absurd is allocated.
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in keys}
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise DataFormatError(f"{where}: unreadable npz ({' '.join(str(exc).split())})") from None
    meta_raw = arrays.pop("meta")
    if meta_raw.dtype.kind != "U" or meta_raw.ndim != 0:
        raise DataFormatError(f"{where}: key 'meta' must be a 0-d JSON string, got {meta_raw.dtype} {meta_raw.shape}")
    try:
        meta = json.loads(str(meta_raw))
    except json.JSONDecodeError as exc:
        raise DataFormatError(f"{where}: key 'meta' is not valid JSON ({exc})") from None
    return arrays, meta


def list_episodes(folder: str | Path) -> list[Path]:
    """The ``.npz`` logs in ``folder``, sorted by name (the stable order datasets use)."""
    return sorted(Path(folder).glob("*.npz"))
