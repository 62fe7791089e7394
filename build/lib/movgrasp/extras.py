"""Optional extras: packages only some commands need, imported when those commands run.

``pip install -e .[lerobot]`` (LeRobot datasets in and out, :mod:`movgrasp.data.lerobot`) and
``pip install -e .[rerun]`` (Rerun recordings, :mod:`movgrasp.analysis.rerun`); ``make setup``
installs both. The core install and every pipeline stage run without them.
"""

from __future__ import annotations

import importlib.util

from movgrasp.errors import MovgraspError

#: How to install each extra (what the error says).
INSTALL = {
    "lerobot": "pip install -e '.[lerobot]' && pip install --no-deps lerobot-dataset==0.4.4 (or: make setup)",
    "rerun": "pip install -e '.[rerun]' (or: make setup)",
}


class MissingExtraError(MovgraspError, ImportError):
    """An optional package is not installed; the message names the pip extra that brings it."""


def require(module: str, extra: str, purpose: str) -> None:
    """Raise :class:`MissingExtraError` naming ``extra`` and how to install it unless ``module`` is installed.

    Only looks (``importlib.util.find_spec``); the caller imports the module itself.
    """
    if importlib.util.find_spec(module) is None:
        raise MissingExtraError(f"{purpose} needs the '{extra}' extra ({module} is not installed): {INSTALL[extra]}")
