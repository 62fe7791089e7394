"""Each failure label is produced by a constructed trial in the real twin."""

import numpy as np
import pytest
from conftest import make_trial, options
from scripted import HoldHome, IdealThenOpen, NaNAt, WaitAndClose

from movgrasp.rollout.policy_sources import IdealPolicy
from movgrasp.rollout.summaries import summarise_logs
from movgrasp.rollout.labels import LabelConfig, closing_steps, returned_home
from movgrasp.rollout.loop import LoopConfig, run_trial

CASES = {
    "": IdealPolicy,                                                        # grasps: no label
    "no_reach": HoldHome,                                                   # never moves
    "early": lambda: WaitAndClose(-0.06, side=-0.035, lift=False),          # closes 6 cm before arrival
    "late": lambda: WaitAndClose(0.03, side=-0.035),                        # closes 3 cm after it passed
    "knocked": lambda: WaitAndClose(side=0.0, z=0.05, closed=True),         # shut fingers in its path
    "dropped": IdealThenOpen,                                               # opens after lifting
    "nan_action": lambda: NaNAt(3),
}


@pytest.mark.parametrize("label", list(CASES))
def test_constructed_case_gets_its_label(env, world, arm, label):
    trial = make_trial("fixed-50", "C", seed=100007)
    log = run_trial(env, CASES[label](), trial.trial_seed, options(trial, world), 140, LoopConfig(), {"task": "table1"})
    summary = summarise_logs([log], LabelConfig(), arm, keep_media=False)[0]
    assert summary["failure"] == label
    assert summary["success"] == int(label == "")
    assert (summary["grasp_time"] != "") == (label == "")


def test_closing_steps_finds_open_to_closed_transitions():
    g = np.array([0.017, 0.017, -0.01, -0.01, 0.017, 0.0, -0.01])
    np.testing.assert_array_equal(closing_steps(g, 0.0175, -0.010), [2, 5])  # 0.0 is past the midpoint


def test_returned_home_needs_leaving_then_waiting():
    cfg = LabelConfig(home_tolerance=0.05, home_wait_steps=3, leave_distance=0.2)
    home = np.zeros((1, 5))
    away = np.full((4, 5), 0.5)
    assert not returned_home(np.concatenate([home, home, home, home]), cfg)        # never left
    assert not returned_home(np.concatenate([home, away, home, home]), cfg)        # back for 2 steps only
    assert returned_home(np.concatenate([home, away, home, home, home]), cfg)
