"""Leader-follower teaching on hardware (paper Sec. IV-A: bilateral-free teleoperation).

The operator moves the *leader* arm by hand (torque off, read only;
:class:`movgrasp.robot.dynamixel.leader.DynamixelLeader`); the *follower*
(torque on) is commanded to the leader's joints at 10 Hz. Each step, in the raw-log
order: read the camera frame and the follower's joints (observation t), read the
leader, send the clipped command t to the follower, sleep to the next tick. The loop
timer reports overruns; a step that overran its period holds the follower instead
of sending a stale command (the watchdog), and what was actually sent is logged.

Each episode is written with :func:`movgrasp.data.episode.write_episode` with
``meta["source"] = "hardware"``. Episodes start and stop from the keyboard
(:class:`KeyInput`, injectable): Enter starts the next episode, ``q`` quits; during
an episode ``s`` + Enter stops it early (it is saved, shorter), otherwise it stops
after ``episode_steps``. Before each episode the follower is brought to the leader's
pose at ``max_step`` per step (not recorded).

:func:`teach_on_hardware` is the ``teach`` stage with ``teach.source=hardware``: it
records the twin's ``slow`` and ``manual`` sets (same folders) this way.
"""

from __future__ import annotations

import logging
import queue
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Protocol

import numpy as np

from movgrasp.data.episode import Episode, write_episode
from movgrasp.robot.dynamixel.calibration import JOINT_NAMES
from movgrasp.robot.dynamixel.leader import DynamixelLeader
from movgrasp.robot.hardware import RecordConfig
from movgrasp.robot.realtime import LoopTimer, deferred_signals, move_to, sigterm_exits

log = logging.getLogger("movgrasp.hardware")


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("movgrasp")
    except Exception:
        return "unknown"


# ----------------------------------------------------------------------------- keys
class KeyInput(Protocol):
    """Keyboard for episode control: ``wait`` blocks for a line, ``poll`` does not."""

    def wait(self, prompt: str) -> str: ...

    def poll(self) -> str | None: ...


class TerminalKeys:
    """Lines from ``input_fn`` (stdin by default), read by a background thread."""

    def __init__(self, input_fn: Callable[[], str] | None = None, print_fn: Callable[[str], None] = print) -> None:
        self._input = input_fn or sys.stdin.readline
        self._print = print_fn
        self._lines: queue.Queue[str] = queue.Queue()
        self._thread = threading.Thread(target=self._read, name="keys", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while True:
            try:
                line = self._input()
            except (EOFError, OSError, ValueError):
                line = ""
            if line == "" and self._input is sys.stdin.readline:
                self._lines.put("q")  # stdin closed
                return
            self._lines.put(line.strip())

    def wait(self, prompt: str) -> str:
        self._print(prompt)
        return self._lines.get()

    def poll(self) -> str | None:
        try:
            return self._lines.get_nowait()
        except queue.Empty:
            return None


# ----------------------------------------------------------------------------- record
def record_episode(leader, follower, config: RecordConfig, keys: KeyInput, timer: LoopTimer,
                   meta: dict) -> Episode:
    """One mirrored episode at ``config.period_s``; returns it (not yet written)."""
    images, joints, commands, stamps = [], [], [], []
    held = 0
    stopped_by = "length"
    timer.overruns = 0
    t0 = timer.start()
    for step in range(config.episode_steps):
        obs = follower.observe()                      # observation t (camera, then one Sync Read)
        target = leader.read()                        # one Sync Read on the leader bus
        if timer.elapsed_in_step() > config.watchdog_s:
            held += 1
            log.warning("teleop: step %d overran its period; the follower holds its position", step)
            sent = follower.hold()
        else:
            sent = follower.send(target)              # command t, clipped (one Sync Write)
        images.append(obs["image"])
        joints.append(obs["joints"])
        commands.append(sent)
        stamps.append(timer.tick - t0)
        if keys.poll() in ("s", "S"):
            stopped_by = "key"
            break
        if step + 1 < config.episode_steps:
            timer.wait()
    follower.hold()
    meta = dict(meta, overruns=timer.overruns, held_steps=held, stopped_by=stopped_by, steps=len(images))
    return Episode(
        images=np.stack(images).astype(np.uint8),
        joints=np.stack(joints).astype(np.float32),
        commands=np.stack(commands).astype(np.float32),
        timestamps=np.asarray(stamps, dtype=np.float64),
        meta=meta,
    )


def record_episodes(leader, follower, config: RecordConfig, keys: KeyInput | None = None,
                    clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
                    print_fn: Callable[[str], None] = print, meta: Mapping[str, Any] | None = None) -> list[Path]:
    """Record one episode per ``config.lanes`` entry; returns the files written.

    ``meta`` entries are added to every episode's ``meta``. Torque goes off on return,
    on any exception, on Ctrl-C and on SIGTERM (``finally``; SIGTERM then exits 143).
    """
    keys = keys if keys is not None else TerminalKeys()
    timer = LoopTimer(config.period_s, clock, sleep, name="teleop")
    with sigterm_exits():
        return _record_all(leader, follower, config, keys, timer, print_fn, dict(meta or {}))


def _record_all(leader, follower, config: RecordConfig, keys: KeyInput, timer: LoopTimer,
                print_fn: Callable[[str], None], extra: dict) -> list[Path]:
    written: list[Path] = []
    try:
        leader.connect()
        follower.connect()
        for k, lane in enumerate(config.lanes):
            index = config.start_index + k
            condition = config.condition_of(k)
            answer = keys.wait(
                f"Episode {index}: lane {lane}, belt {condition}, object {config.object}. "
                "Enter = start (s + Enter stops early), q = quit"
            )
            if answer.strip().lower() == "q":
                break
            move_to(follower, leader.read(), config.sync_tolerance, config.sync_timeout_s, timer)
            meta = {
                "source": "hardware",
                "lane": lane,
                "condition": condition,
                "object": config.object,
                "operator": config.operator,
                "seed": None,
                "fps": 1.0 / config.period_s,
                "version": _version(),
                "episode": index,
                "dry_run": bool(follower.dry_run),
                "follower_calibration": str(follower.config.calibration),
                "leader_calibration": str(leader.config.calibration),
                "joint_names": list(JOINT_NAMES),
                **extra,
            }
            episode = record_episode(leader, follower, config, keys, timer, meta)
            if episode.length < 2:
                print_fn(f"episode {index}: only {episode.length} step recorded; not written")
                continue
            path = Path(config.out_dir) / config.file_pattern.format(index=index, lane=lane, condition=condition)
            write_episode(path, episode)
            written.append(path)
            print_fn(f"episode {index}: {episode.length} steps, {episode.meta['overruns']} overruns -> {path}")
    finally:
        with deferred_signals():
            follower.disconnect()
            leader.disconnect()
    return written


# ----------------------------------------------------------------------------- teach stage
#: The key that sets how many demonstrations each set has.
SET_LENGTH_KEYS = {"slow": "teach.slow_lanes", "manual": "teach.manual_limit"}


def teach_on_hardware(teach_cfg, hardware, keys: KeyInput | None = None, root: str | Path = ".",
                      print_fn: Callable[[str], None] = print) -> dict[str, list[Path]]:
    """The ``teach`` stage with ``teach.source=hardware``: the twin's two sets, taught on the arm.

    ``teach_cfg`` is a :class:`movgrasp.teleop.record.TeachConfig`, ``hardware`` a
    :class:`movgrasp.robot.hardware.HardwareConfig` (``robot=hardware``). The sets
    follow the twin's plan (:func:`movgrasp.teleop.record.demo_plan`): ``slow`` is one
    episode per ``teach.slow_lanes`` entry at ``teach.slow_rpm``, ``manual`` one per
    planned manual demonstration (its lane and belt speed; the release timing is the
    operator's own), none when ``teach.manual_limit`` is 0. Each episode is recorded with
    :func:`record_episodes` and ``robot.record``'s timing into ``<root>/teach.slow_dir`` and
    ``<root>/teach.manual_dir``, named ``<set>_<index>_<lane>_<condition>.npz``.

    Both folders are replaced whole, together, once every episode of both sets is recorded;
    a set the operator quits (``q``) stops the stage with an error and leaves both as they were.
    """
    import dataclasses

    from movgrasp.errors import MovgraspError
    from movgrasp.io import atomic_dirs
    from movgrasp.robot.camera import Camera
    from movgrasp.robot.dynamixel.follower import DynamixelFollower
    from movgrasp.teleop.record import demo_plan

    plan = demo_plan(teach_cfg.validate())
    keys = keys if keys is not None else TerminalKeys()
    leader = DynamixelLeader(hardware.leader)
    follower = DynamixelFollower(hardware.follower, camera=Camera(hardware.camera))
    written: dict[str, list[Path]] = {}
    sets = (("slow", teach_cfg.slow_dir), ("manual", teach_cfg.manual_dir))
    # Both sets are staged and swapped in together (a failed or quit second set leaves both as they were).
    with atomic_dirs(*(Path(root) / folder for _, folder in sets)) as tmps:
        for (set_name, folder), tmp in zip(sets, tmps):
            specs = plan[set_name]
            target = Path(root) / folder
            files: list[Path] = []
            if specs:
                config = dataclasses.replace(
                    hardware.record, out_dir=str(tmp), lanes=tuple(s.lane for s in specs),
                    conditions=tuple(f"fixed-{s.rpm:g}" for s in specs), object=teach_cfg.object,
                    file_pattern=f"{set_name}_{{index:02d}}_{{lane}}_{{condition}}.npz", start_index=0,
                )
                files = record_episodes(leader, follower, config, keys, print_fn=print_fn, meta={"set": set_name})
                if len(files) != len(specs):
                    raise MovgraspError(
                        f"teach: {len(files)} of {len(specs)} {set_name} demonstrations were recorded; {target} "
                        f"is left as it was, as is the other set's folder (record every episode of the set, "
                        f"or shorten {SET_LENGTH_KEYS[set_name]})"
                    )
            written[set_name] = [target / f.name for f in files]
    return written
