"""Teleoperation: the ideal ground-truth controller, the scripted operator and the teaching
recorder for the twin (paper Sec. IV-A/B); leader-follower recording for hardware.

Names load lazily so that a hardware-only user never imports MuJoCo.
"""

from __future__ import annotations

from importlib import import_module

_EXPORTS = {
    "IdealConfig": "movgrasp.teleop.ideal",
    "IdealController": "movgrasp.teleop.ideal",
    "OperatorConfig": "movgrasp.teleop.operator",
    "ScriptedOperator": "movgrasp.teleop.operator",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'movgrasp.teleop' has no attribute {name!r}")
