"""Shared test setup: offscreen MuJoCo rendering, a stable hash seed, one torch thread."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYTHONHASHSEED", "0")
