"""The repository's ``conf/eval/default.yaml`` as a plain mapping, and the grid parsed from it.

Shared by the grid tests (``test_grid.py``, ``test_grid_values.py``); ``conftest.py`` serves
the mapping as the ``conf`` fixture.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from movgrasp.rollout.grid import GridConfig, parse_grid
from movgrasp.world import WorldConfig

CONF = Path(__file__).resolve().parents[2] / "conf" / "eval" / "default.yaml"


def load_eval_conf() -> dict[str, Any]:
    return yaml.safe_load(CONF.read_text())


def grid_from(conf: dict[str, Any], **changes: Any) -> GridConfig:
    """The grid of ``conf`` with top-level keys replaced by ``changes``, in the default world."""
    c = dict(conf, **changes)
    world = WorldConfig()
    return parse_grid(c["tasks"], c["run_tasks"], c["objects"], c["seed_base"], c["taught_lanes"],
                      lanes_y=world.lanes, rpm_limits=world.rpm_limits)
