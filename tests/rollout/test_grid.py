"""The evaluation grid parses from conf/eval/default.yaml and seeds trials stably."""

import pytest

from movgrasp.errors import ConfigError
from movgrasp.rollout.grid import build_trials, trial_seed
from movgrasp.vocabulary import CONDITIONS, LANES, TAUGHT_LANES

from eval_grid import grid_from  # tests/rollout is on sys.path (conftest.py)


def test_default_grid_is_table1_of_the_paper(conf):
    grid = grid_from(conf, run_tasks=["table1"])
    table1 = grid.tasks["table1"]
    assert table1.conditions == CONDITIONS
    assert table1.lanes == LANES
    assert table1.trials == 20 and table1.episode_steps == 140
    trials = build_trials(grid)
    assert len(trials) == 8 * 5 * 20
    assert {t.lane for t in trials if t.positions == "taught"} == set(TAUGHT_LANES) == {"A", "C", "E"}
    assert {t.lane for t in trials if t.positions == "untaught"} == {"B", "D"}


def test_every_task_parses_and_seeds_are_unique_and_in_the_evaluation_range(conf):
    grid = grid_from(conf)
    trials = build_trials(grid)
    assert {t.task for t in trials} == set(conf["run_tasks"])
    seeds = [t.trial_seed for t in trials]
    assert len(set(seeds)) == len(seeds)
    assert min(seeds) >= 100000
    keys = [(t.task, t.condition, t.lane, t.object, t.trial) for t in trials]
    assert len(set(keys)) == len(keys)
    disturbance = [t for t in trials if t.task == "disturbance"]
    assert {t.event for t in disturbance} == {"lane_push", "take_off_put_back"}
    assert all(t.episode_steps > 140 for t in disturbance)
    assert len([t for t in trials if t.task == "rolling-ball"]) >= 20
    objects = {t.object for t in trials if t.task == "untaught-objects"}
    assert {"red_ball", "red_box", "red_apple", "blue_container", "silver_can", "red_cylinder_large"} <= objects
    assert all(t.condition == "fixed-88" for t in trials if t.task == "untaught-objects")


def test_seed_of_a_trial_does_not_depend_on_what_else_is_selected(conf):
    full = {t.key: t.trial_seed for t in build_trials(grid_from(conf))}
    tasks = dict(conf["tasks"])
    tasks["table1"] = dict(tasks["table1"], conditions=["random"], lanes=["D"], trials=3)
    small = build_trials(grid_from(conf, tasks=tasks, run_tasks=["table1"]))
    assert len(small) == 3
    for t in small:
        assert full[t.key] == t.trial_seed
    # a fixed formula, the same in every process (no hash())
    assert trial_seed(100000, "table1", "fixed-50", "A", 0, 0) == 100000
    assert trial_seed(100000, "table1", "fixed-50", "A", 0, 7) == 100007
    assert trial_seed(100000, "table1", "fixed-68", "B", 0, 1) == 100000 + 1 + 1000 * (20 * (1 + 10 * 1))


@pytest.mark.parametrize(
    "path, value, message",
    [
        (("run_tasks",), ["table2"], "unknown name 'table2'"),
        (("tasks", "table1", "conditions"), ["fixed-60.0"], "eval.tasks.table1.conditions: unknown name 'fixed-60.0'"),
        (("tasks", "table1", "lanes"), ["F"], "eval.tasks.table1.lanes: unknown name 'F'"),
        (("tasks", "untaught-objects", "objects"), ["green_pear"], "unknown name 'green_pear'"),
        (("tasks", "table1", "trials"), 0, "eval.tasks.table1.trials: expected an integer >= 1"),
        (("tasks", "table1", "events"), ["earthquake"], "unknown name 'earthquake'"),
        (("tasks", "table1", "lanes"), [], "the list is empty"),
        (("seed_base",), 5, "eval.seed_base"),
    ],
)
def test_bad_grid_inputs_name_the_key(conf, path, value, message):
    import copy

    c = copy.deepcopy(conf)
    node = c
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        grid_from(c)


def test_unknown_task_key_is_refused(conf):
    import copy

    c = copy.deepcopy(conf)
    c["tasks"]["table1"]["trails"] = 3
    with pytest.raises(ConfigError, match=r"eval\.tasks\.table1: unknown keys \[.trails.\]"):
        grid_from(c)
