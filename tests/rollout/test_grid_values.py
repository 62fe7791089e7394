"""Any speed, any position (issue 20): condition and lane parsing, taught classification, and seeds.

The first two tests pin today's grid and profiles (digests taken before the change): the paper's
trials, seeds and belt profiles must stay byte-identical.
"""

import hashlib
import json
import re

import pytest

from movgrasp.errors import ConfigError
from movgrasp.rollout.grid import build_trials, trial_seed
from movgrasp.vocabulary import CONDITIONS, LANES, TASKS
from movgrasp.world.profiles import BeltProfile

from eval_grid import grid_from  # tests/rollout is on sys.path (conftest.py)


def paper_grid(conf):
    """The paper's tasks of the configured grid (``generalisation``, beyond the paper, left out)."""
    return grid_from(conf, run_tasks=[t for t in conf["run_tasks"] if t != "generalisation"])


def test_the_paper_grid_is_unchanged(conf):
    trials = build_trials(paper_grid(conf))
    text = "\n".join(",".join(str(v) for v in t.to_dict().values()) for t in trials)
    assert len(trials) == 1020
    assert hashlib.sha256(text.encode()).hexdigest() == "2de454bdbdde99f875a6feeb5e26a150630e16acd3fcafa314eff4a394d980ca"
    assert [t.trial_seed for t in trials[::400]] == [100000, 900000, 2100000]


def test_table1_profiles_are_unchanged():
    profiles = [BeltProfile.from_condition(c, s).to_dict() for c in CONDITIONS for s in (0, 100123, 2**31 + 5)]
    digest = hashlib.sha256(json.dumps(profiles).encode()).hexdigest()
    assert digest == "dad580b5c9f3ce192549ef330b77a244ced3128631a5f54c3fbcbb28e9b07e1f"


def _table1(conf, **task):
    tasks = dict(conf["tasks"])
    tasks["table1"] = dict(tasks["table1"], **task)
    return grid_from(conf, tasks=tasks, run_tasks=["table1"])


def test_any_speed_and_position_in_range_parse(conf):
    grid = _table1(conf, conditions=["fixed-65", "step-50-67.5", "fixed-68"], lanes=["A", 0.158, 0.1725, 0.12])
    spec = grid.tasks["table1"]
    assert spec.conditions == ("fixed-65", "step-50-67.5", "fixed-68")
    assert spec.lanes == ("A", "0.158", "0.1725", "0.12")
    assert BeltProfile.from_condition("step-50-67.5", 3).rpms == (50.0, 67.5)
    assert BeltProfile.from_condition("fixed-65").rpms == (65.0,)


@pytest.mark.parametrize("task, message", [
    ({"conditions": ["fixed-170"]}, "eval.tasks.table1.conditions: fixed-170 is outside world.rpm_limits [20, 160]"),
    ({"conditions": ["step-10-80"]}, "eval.tasks.table1.conditions: step-10-80 is outside world.rpm_limits"),
    ({"conditions": ["fixed-65.0"]}, "eval.tasks.table1.conditions: unknown name 'fixed-65.0'"),
    ({"conditions": ["step-60-60"]}, "eval.tasks.table1.conditions: unknown name 'step-60-60'"),
    ({"conditions": ["piecewise"]}, "eval.tasks.table1.conditions: unknown name 'piecewise'"),
    ({"lanes": [0.3]}, "eval.tasks.table1.lanes: 0.3 m is outside the lanes' span world.lanes [0.12, 0.22] m"),
    ({"lanes": [0.15825]}, "eval.tasks.table1.lanes: 0.15825 m: give a position to 4 decimals"),
    ({"lanes": [True]}, "eval.tasks.table1.lanes: expected a lane letter or a position in metres"),
    ({"lanes": [0.158, 0.1580]}, "eval.tasks.table1.lanes: names listed twice"),
    ({"lanes": ["0.158"]}, "eval.tasks.table1.lanes: unknown name '0.158'"),
])
def test_out_of_range_or_unknown_values_name_the_key(conf, task, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        _table1(conf, **task)


def test_profiles_refuse_speeds_outside_the_range():
    with pytest.raises(ConfigError, match=r"profile: condition 'fixed-130' is outside rpm_range \[50, 100\]"):
        BeltProfile.from_condition("fixed-130")
    assert BeltProfile.from_condition("fixed-130", rpm_range=(30.0, 150.0)).rpms == (130.0,)


def test_taught_is_decided_by_distance_to_a_taught_lane(conf):
    # C is at 0.17 m (world.lanes), B at 0.145 m; the tolerance is 5 mm.
    lanes = ["A", "B", "C", "D", "E", 0.17, 0.1749, 0.175, 0.1751, 0.158, 0.145]
    trials = build_trials(_table1(conf, conditions=["fixed-50"], lanes=lanes, trials=1))
    assert {t.lane: t.positions for t in trials} == {
        "A": "taught", "B": "untaught", "C": "taught", "D": "untaught", "E": "taught",
        "0.17": "taught", "0.1749": "taught", "0.175": "taught", "0.1751": "untaught",
        "0.158": "untaught", "0.145": "untaught",
    }


def test_new_seeds_stay_apart_from_the_paper_grid_and_from_each_other(conf):
    paper = {t.trial_seed for t in build_trials(paper_grid(conf))}
    # Every seed the paper scheme can give (any task, Table I condition, lane letter, object, trial).
    paper_max = max(trial_seed(100000, task, c, lane, 19, 999) for task in TASKS for c in CONDITIONS for lane in LANES)
    conditions = ["fixed-50", "fixed-65", "fixed-65.5", "fixed-100", "step-50-100", "step-100-50", "step-50-67.5",
                  "step-67.5-50", "step-65-70", "step-70-65", "random"]
    lanes = ["A", "E", 0.12, 0.1201, 0.158, 0.22]
    seeds = {}
    for task in TASKS:
        for c in conditions:
            for lane in lanes:
                label = lane if isinstance(lane, str) else f"{lane:g}"
                for obj in (0, 19):
                    for trial in (0, 999):
                        seeds[(task, c, label, obj, trial)] = trial_seed(100000, task, c, label, obj, trial)
    assert len(set(seeds.values())) == len(seeds)
    new = {k: s for k, s in seeds.items() if k[1] not in CONDITIONS or k[2] not in LANES}
    assert min(new.values()) > paper_max and not set(new.values()) & paper
    assert max(seeds.values()) < 2**63  # an int64 column of trials.csv
    # The same in every process: a fixed formula.
    assert trial_seed(100000, "table1", "fixed-65", "C", 0, 0) == 100000 + 1000 * (20000 + 20 * 10 * (660 * 10010 + 2))
    assert trial_seed(100000, "table1", "fixed-50", "0.158", 0, 0) == 100000 + 1000 * (20000 + 20 * 10 * (0 * 10010 + 1590))


def test_a_trial_keeps_its_seed_when_new_values_join_the_grid(conf):
    paper = {t.key: t.trial_seed for t in build_trials(paper_grid(conf))}
    mixed = build_trials(_table1(conf, conditions=["fixed-65", "fixed-68"], lanes=["B", 0.158]))
    assert [paper[t.key] for t in mixed if t.key in paper] == [t.trial_seed for t in mixed if t.key in paper]
    assert len([t for t in mixed if t.key in paper]) == 20
