"""Dynamixel (Protocol 2.0, XM430-W350) backend of the OpenManipulator-X arm.

Modules: ``tables`` (control table as data), ``bus`` (sync read/write on
``dynamixel_sdk``), ``calibration`` (ticks <-> rad/m, JSON files), ``calibrate`` (the
command), ``follower`` (the ``Robot``), ``leader`` (the hand-moved arm of teaching).
Names are imported lazily, so importing this package does not need ``dynamixel_sdk``
or a serial port.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "BusConfig": "bus",
    "DynamixelBus": "bus",
    "Calibration": "calibration",
    "CalibrateConfig": "calibration",
    "JointCalibration": "calibration",
    "load_calibration": "calibration",
    "save_calibration": "calibration",
    "calibrate_arm": "calibration",
    "FollowerConfig": "follower",
    "DynamixelFollower": "follower",
    "LeaderConfig": "leader",
    "DynamixelLeader": "leader",
    "OperatingMode": "tables",
    "XM430_W350": "tables",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        module = importlib.import_module(f"{__name__}.{_EXPORTS[name]}")
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

