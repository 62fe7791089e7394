"""LeRobot datasets in and out: raw teaching logs and augmented datasets as LeRobotDataset v3.0.

Reading and writing go through LeRobot's own dataset code (``LeRobotDataset`` of the
``lerobot-dataset`` package, LeRobot 0.4.4's ``lerobot.datasets`` as a standalone
package; ``pip install -e .[lerobot]``, see :mod:`movgrasp.extras`), imported on first use.
The file layout is LeRobot's; this package only maps features.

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

Modules: :mod:`~movgrasp.data.lerobot.api` (LeRobot's dataset code, imported on first use,
and the feature names both directions share), :mod:`~movgrasp.data.lerobot.importer`,
:mod:`~movgrasp.data.lerobot.exporter` and :mod:`~movgrasp.data.lerobot.cli` (the command
line above). Their public names are re-exported here.
"""

from movgrasp.data.lerobot.api import (
    ACTION_KEY,
    AUGMENTATION_KEY,
    AUGMENTATION_NAMES,
    CAMERA_KEY,
    JOINT_NAMES,
    LOG_VERSION,
    SIDECAR,
    SIDECAR_FORMAT,
    STATE_KEY,
    VIDEO_BLOCK,
    lerobot_api,
)
from movgrasp.data.lerobot.cli import main
from movgrasp.data.lerobot.exporter import ExportConfig, export_lerobot, lerobot_features
from movgrasp.data.lerobot.importer import ImportConfig, check_fps, import_lerobot, open_lerobot, resample_steps, select_entries

__all__ = [
    "ACTION_KEY",
    "AUGMENTATION_KEY",
    "AUGMENTATION_NAMES",
    "CAMERA_KEY",
    "JOINT_NAMES",
    "LOG_VERSION",
    "SIDECAR",
    "SIDECAR_FORMAT",
    "STATE_KEY",
    "VIDEO_BLOCK",
    "ExportConfig",
    "ImportConfig",
    "check_fps",
    "export_lerobot",
    "import_lerobot",
    "lerobot_api",
    "lerobot_features",
    "main",
    "open_lerobot",
    "resample_steps",
    "select_entries",
]
