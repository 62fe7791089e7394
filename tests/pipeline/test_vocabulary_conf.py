"""The yaml copies in conf/ of the paper's names and shared facts equal their one Python definition
(movgrasp.vocabulary; the speed-ratio grid in movgrasp.data.augmentation).

A config file must spell its defaults out (Hydra composes them into params.yaml), so these
values stay in yaml; this test keeps them equal to the definitions the code uses.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from movgrasp.analysis.tables import ROBUSTNESS_TASKS
from movgrasp.data.augmentation import SPEED_RATIOS
from movgrasp.vocabulary import CONDITIONS, IMAGE_SHAPE, LANES, TASKS, TAUGHT_LANES

CONF = Path(__file__).resolve().parents[2] / "conf"


def _load(name: str) -> dict:
    return yaml.safe_load((CONF / name).read_text(encoding="utf-8"))


def test_eval_conf_names():
    conf = _load("eval/default.yaml")
    assert tuple(conf["taught_lanes"]) == TAUGHT_LANES
    assert tuple(conf["run_tasks"]) == TASKS
    assert set(conf["tasks"]) == set(TASKS)
    assert tuple(conf["tasks"]["table1"]["conditions"]) == CONDITIONS
    assert tuple(conf["tasks"]["table1"]["lanes"]) == LANES


def test_report_conf_names():
    conf = _load("report/default.yaml")
    assert tuple(conf["taught_lanes"]) == TAUGHT_LANES
    assert tuple(conf["lanes"]) == LANES
    assert tuple(conf["tables"]["conditions"]) == CONDITIONS
    assert tuple(conf["tables"]["robustness_tasks"]) == ROBUSTNESS_TASKS
    assert tuple(conf["pca"]["lanes"]) == TAUGHT_LANES


def test_world_teach_and_hardware_conf_lanes():
    assert tuple(_load("world/default.yaml")["lanes"]) == LANES
    teach = _load("teach/default.yaml")
    assert tuple(teach["slow_lanes"]) == tuple(teach["manual_lanes"]) == TAUGHT_LANES
    assert tuple(_load("robot/hardware.yaml")["record"]["lanes"]) == TAUGHT_LANES


def test_image_shape_in_conf():
    world = _load("world/default.yaml")
    assert (world["image_height"], world["image_width"]) == IMAGE_SHAPE[:2]
    camera = _load("robot/hardware.yaml")["camera"]
    assert (camera["height"], camera["width"]) == IMAGE_SHAPE[:2]
    models = sorted((CONF / "models").glob("*.yaml"))
    assert models
    for path in models:
        model = yaml.safe_load(path.read_text(encoding="utf-8"))
        assert (model["image_height"], model["image_width"], model["image_channels"]) == IMAGE_SHAPE, path.name


def test_speed_ratio_grid_in_conf():
    assert tuple(_load("augment/default.yaml")["proposed"]["speed_ratios"]) == SPEED_RATIOS
    assert tuple(_load("report/default.yaml")["pca"]["speed_ratios"]) == SPEED_RATIOS
