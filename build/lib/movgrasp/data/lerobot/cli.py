"""LeRobot datasets in and out: raw teaching logs and augmented datasets as LeRobotDataset v3.0.

The command line, ``python -m movgrasp.data.lerobot import|export`` (the package
docstring, :mod:`movgrasp.data.lerobot`, has the mapping and the examples); the first
paragraph above is its ``--help`` description.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from movgrasp.data.lerobot.exporter import ExportConfig, export_lerobot
from movgrasp.data.lerobot.importer import ImportConfig, import_lerobot
from movgrasp.errors import MovgraspError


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
