"""Shared test setup: offscreen MuJoCo rendering, a stable hash seed, one torch thread, slow files first."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYTHONHASHSEED", "0")


def pytest_collection_modifyitems(config, items):
    """Files holding slow tests run first (order otherwise kept). Under ``make test``'s
    ``pytest-xdist --dist loadfile`` a file is one unit of work, so the longest files
    (the small-config repros) start at once on different workers instead of last on one."""
    slow_files = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow_files)
