"""The speed/phase index rules of paper III-A: hand-worked cases, properties, golden grid, bad input.

The golden file ``tests/data/golden/augmentation_grid.json`` holds the source steps and
masks of the paper's grid (one 140-step source × ratios 1, 1.5, 2 × delays 0, +10, +20,
and the test grid 1.25, 1.75 × +5, +15). Regenerate it after a deliberate change of the
rules with::

    MOVGRASP_REGENERATE_GOLDEN=1 .venv/bin/python -m pytest tests/data/test_augmentation.py -k golden
"""

from __future__ import annotations

import json
import math
import os
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from movgrasp.data.augmentation import (
    AugmentConfig,
    DatasetSpec,
    augment_config_from_dict,
    augment_indices,
    augmentation_grid,
    change_indices,
    change_step,
    exact_ratio,
    grasp_step,
    joint_steps,
    pad_to_length,
    phase_indices,
    speed_indices,
)
from movgrasp.errors import ConfigError

GOLDEN = Path(__file__).parent / "golden" / "augmentation_grid.json"


# --- speed: hand-worked cases -----------------------------------------------------------


def test_ratio_one_keeps_every_step():
    np.testing.assert_array_equal(speed_indices(140, 1.0), np.arange(140))


def test_ratio_three_halves_keeps_two_of_three():
    assert speed_indices(12, 1.5).tolist() == [0, 1, 3, 4, 6, 7, 9, 10]
    assert speed_indices(140, 1.5)[:8].tolist() == [0, 1, 3, 4, 6, 7, 9, 10]
    assert len(speed_indices(140, 1.5)) == 94  # ceil(140 / 1.5)


def test_ratio_two_keeps_one_of_two():
    assert speed_indices(9, 2.0).tolist() == [0, 2, 4, 6, 8]
    assert len(speed_indices(140, 2.0)) == 70


def test_ratio_five_quarters_keeps_four_of_five():
    assert speed_indices(12, 1.25).tolist() == [0, 1, 2, 3, 5, 6, 7, 8, 10, 11]
    assert len(speed_indices(140, 1.25)) == 112


def test_ratio_seven_quarters():
    assert speed_indices(15, 1.75).tolist() == [0, 1, 3, 5, 7, 8, 10, 12, 14]
    assert len(speed_indices(140, 1.75)) == 80


def test_decimal_ratio_is_exact_not_the_float_below_it():
    # 1.15 as a binary float is 1.1499999999999999; floor(20 * that) would be 22.
    assert exact_ratio(1.15) == Fraction(23, 20)
    assert speed_indices(30, 1.15)[20] == 23
    assert speed_indices(30, 1.1)[10] == 11


# --- speed and phase: properties --------------------------------------------------------

ratios = st.one_of(
    st.fractions(min_value=1, max_value=20, max_denominator=50).map(lambda f: float(f)),
    st.floats(min_value=1.0, max_value=20.0, allow_nan=False, allow_infinity=False),
)


@settings(max_examples=300, deadline=None)
@given(n=st.integers(2, 400), r=ratios)
def test_speed_index_rule(n, r):
    exact = Fraction(repr(r))
    count = math.ceil(n / exact)
    if count < 2:
        with pytest.raises(ConfigError, match="speed_ratio"):
            speed_indices(n, r)
        return
    idx = speed_indices(n, r)
    assert idx.dtype == np.int64
    assert len(idx) == count
    assert idx.tolist() == [math.floor(k * exact) for k in range(count)]
    assert idx[0] == 0 and idx[-1] < n and math.floor(count * exact) >= n
    steps = np.diff(idx)
    assert set(steps.tolist()) <= {math.floor(exact), math.ceil(exact)}
    if exact.denominator == 1:
        assert set(steps.tolist()) == {int(exact)}


@settings(max_examples=200, deadline=None)
@given(n=st.integers(2, 300), r=st.sampled_from([1.0, 1.25, 1.5, 1.75, 2.0, 3.0]), d=st.integers(-300, 300))
def test_phase_shift_lengths_and_content(n, r, d):
    fast = speed_indices(n, r) if math.ceil(n / r) >= 2 else None
    if fast is None:
        return
    if d < 0 and len(fast) + d < 2:
        with pytest.raises(ConfigError, match="delay_steps"):
            phase_indices(fast, d)
        return
    out = augment_indices(n, r, d)
    assert len(out) == len(fast) + d
    if d >= 0:
        assert (out[:d] == fast[0]).all()
        np.testing.assert_array_equal(out[d:], fast)
    else:
        np.testing.assert_array_equal(out, fast[-d:])


@settings(max_examples=200, deadline=None)
@given(n=st.integers(2, 200), extra=st.integers(0, 100))
def test_pad_repeats_the_last_step_and_masks_it(n, extra):
    seq = np.arange(n) * 3
    out, mask, cropped = pad_to_length(seq, n + extra)
    assert cropped == 0 and len(out) == n + extra
    assert mask.tolist() == [True] * n + [False] * extra
    np.testing.assert_array_equal(out[:n], seq)
    assert (out[n:] == seq[-1]).all()


def test_pad_crops_at_most_max_crop():
    out, mask, cropped = pad_to_length(np.arange(160), 140, max_crop=20)
    assert cropped == 20 and mask.all()
    np.testing.assert_array_equal(out, np.arange(140))
    with pytest.raises(ConfigError, match="augment.length: target length 140 is shorter than a sequence of 161"):
        pad_to_length(np.arange(161), 140, max_crop=20, key="augment.length")


# --- the grid ---------------------------------------------------------------------------


def test_grid_is_the_cartesian_product_in_order():
    grid = augmentation_grid([140, 140, 140], (1.0, 1.5, 2.0), (0, 10, 20), 140)
    assert len(grid) == 27
    assert [(e.source, e.speed_ratio, e.delay_steps) for e in grid] == [
        (s, r, d) for s in range(3) for r in (1.0, 1.5, 2.0) for d in (0, 10, 20)
    ]
    for e in grid:
        assert e.steps.shape == (140,) and e.mask.shape == (140,)
    original = grid[0]
    np.testing.assert_array_equal(original.steps, np.arange(140))
    assert original.mask.all() and original.cropped_steps == 0
    # ratio 1 delayed by 20: the window holds 20 copies of step 0, then steps 0..119
    late = grid[2]
    assert late.cropped_steps == 20 and late.mask.all()
    np.testing.assert_array_equal(late.steps, np.r_[np.zeros(20, int), np.arange(120)])
    # ratio 2 delayed by 10: 10 + 70 real steps, then 60 repeats of step 138
    e = grid[7]
    assert (e.speed_ratio, e.delay_steps) == (2.0, 10)
    assert e.mask.sum() == 80 and (e.steps[80:] == 138).all()


def test_grid_without_crop_rejects_a_delay_past_the_length():
    with pytest.raises(ConfigError, match=r"augment.length: .*shorter than a sequence of 150.*speed ratio 1.0, delay 10"):
        augmentation_grid([140], (1.0,), (10,), 140, crop_delayed_tail=False)
    grid = augmentation_grid([140], (1.0,), (10,), None)  # null length = the source length; crop on
    assert len(grid[0].steps) == 140 and grid[0].cropped_steps == 10


def _golden_payload():
    out = {}
    for name, ratios, delays in (("proposed", (1.0, 1.5, 2.0), (0, 10, 20)), ("test", (1.25, 1.75), (5, 15))):
        out[name] = [
            {
                "speed_ratio": e.speed_ratio,
                "delay_steps": e.delay_steps,
                "steps": e.steps.tolist(),
                "real_steps": int(e.mask.sum()),
                "cropped_steps": e.cropped_steps,
            }
            for e in augmentation_grid([140], ratios, delays, 140)
        ]
    return out


def test_golden_grid():
    payload = _golden_payload()
    if os.environ.get("MOVGRASP_REGENERATE_GOLDEN"):
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        blocks = [
            f'  "{name}": [\n' + ",\n".join("    " + json.dumps(entry) for entry in entries) + "\n  ]"
            for name, entries in payload.items()
        ]
        GOLDEN.write_text("{\n" + ",\n".join(blocks) + "\n}\n")  # one line per sequence: reviewable diffs
    assert payload == json.loads(GOLDEN.read_text())


# --- speed changes within a sequence (this project's extension) ------------------------


def test_change_from_one_to_two_doubles_the_stride_at_the_change_step():
    steps, k = change_indices(20, 1.0, 2.0, 5)
    np.testing.assert_array_equal(steps, [0, 1, 2, 3, 4, 5, 7, 9, 11, 13, 15, 17, 19])
    assert k == 5  # output step 5 shows source step 5; from there on the belt runs twice as fast


def test_change_from_two_to_one_halves_the_stride():
    steps, k = change_indices(12, 2.0, 1.0, 5)
    np.testing.assert_array_equal(steps, [0, 2, 4, 6, 7, 8, 9, 10, 11])
    assert k == 3  # the first position at or past source step 5 is 6


def test_change_positions_are_exact_fractions():
    steps, k = change_indices(12, 1.5, 1.0, 3)
    np.testing.assert_array_equal(steps, [0, 1, 3, 4, 5, 6, 7, 8, 9, 10, 11])
    assert k == 2
    steps, k = change_indices(10, 1.0, 1.5, 100)  # a change after the end never happens
    np.testing.assert_array_equal(steps, np.arange(10))
    assert k == 10


@given(n=st.integers(10, 200), r1=st.sampled_from([1.0, 1.25, 1.5, 2.0]), r2=st.sampled_from([1.0, 1.5, 2.0, 3.0]),
       c=st.integers(1, 150))
@settings(max_examples=60, deadline=None)
def test_change_is_speed_indices_before_and_after(n, r1, r2, c):
    steps, k = change_indices(n, r1, r2, c)
    before = speed_indices(n, r1)
    np.testing.assert_array_equal(steps[:k], before[:k])  # identical to the fixed ratio up to the change
    assert (np.diff(steps) >= 0).all() and steps[-1] < n
    if k < len(steps):
        start = Fraction(repr(r1)) * k  # exact position at the change
        expected = [math.floor(start + Fraction(repr(r2)) * j) for j in range(len(steps) - k)]
        np.testing.assert_array_equal(steps[k:], expected)


def test_change_step_lies_lead_belt_seconds_before_the_grasp():
    assert change_step(32, 1.0, 0.5, 10.0) == 27
    assert change_step(32, 2.0, 0.5, 10.0) == 22  # at 2x the source runs 2 steps per belt step
    assert change_step(32, 2.0, 1.5, 10.0) == 2
    assert change_step(10, 2.0, 1.5, 10.0) == 1  # never before the first step


def test_grasp_step_is_the_first_closing_command():
    gripper = np.r_[np.full(31, 0.017), np.full(20, -0.010), np.full(5, 0.017)]
    assert grasp_step(gripper) == 31
    assert grasp_step(np.full(40, 0.017)) == 0  # never closes


def test_grid_appends_changes_after_each_sources_fixed_ratios():
    grid = augmentation_grid([140, 140], (1.0, 2.0), (0, 10), 140, speed_changes=[(1.0, 2.0), (2.0, 1.0)],
                             change_leads_s=(0.5, 1.5), grasp_steps=[32, 40])
    assert len(grid) == 2 * (2 * 2 + 2 * 2 * 2)
    first = grid[:12]
    assert [(e.speed_ratio, e.speed_ratio_to, e.delay_steps) for e in first] == (
        [(1.0, None, 0), (1.0, None, 10), (2.0, None, 0), (2.0, None, 10)]
        + [(r1, r2, d) for r1, r2 in ((1.0, 2.0), (2.0, 1.0)) for _ in (0.5, 1.5) for d in (0, 10)])
    assert {e.source for e in first} == {0} and {e.source for e in grid[12:]} == {1}
    e = grid[4]  # source 0, 1 -> 2, 0.5 s before the grasp at step 32: change at source step 27
    expected, k = change_indices(140, 1.0, 2.0, 27)
    np.testing.assert_array_equal(e.steps[: e.mask.sum()], expected)
    assert e.change_output_step == k == 27
    assert grid[5].change_output_step == 37  # the delay of 10 moves the change with the sequence
    assert all(e.change_output_step is None for e in grid[:4])
    # without changes the grid is exactly the paper's
    plain = augmentation_grid([140, 140], (1.0, 2.0), (0, 10), 140)
    assert [(e.steps.tolist(), e.mask.tolist()) for e in plain] == [
        (e.steps.tolist(), e.mask.tolist()) for e in grid if e.speed_ratio_to is None]


@pytest.mark.parametrize(
    ("changes", "leads", "match"),
    [
        ([(1.0, 1.0)], (0.5,), r"augment.proposed.speed_changes: \[1.0, 1.0\] does not change the speed"),
        ([(1.0, 2.0), (1.0, 2.0)], (0.5,), r"augment.proposed.speed_changes: duplicate entry"),
        ([(1.0,)], (0.5,), r"augment.proposed.speed_changes: each entry must be a pair"),
        ([(0.5, 1.0)], (0.5,), r"augment.proposed.speed_changes: speed ratio 0.5 < 1"),
        ("fast", (0.5,), r"augment.proposed.speed_changes: must be a list"),
        ([(1.0, 2.0)], (0.0,), r"augment.proposed.change_leads_s: leads must be seconds > 0"),
        ([(1.0, 2.0)], (), r"augment.proposed.change_leads_s: must list at least one"),
    ],
)
def test_bad_speed_changes_name_the_config_key(changes, leads, match):
    with pytest.raises(ConfigError, match=match):
        augmentation_grid([140], (1.0,), (0,), 140, key="augment.proposed", speed_changes=changes,
                          change_leads_s=leads, grasp_steps=[32])


def test_speed_changes_from_dict():
    config = augment_config_from_dict({"proposed": {"source": "slow", "speed_changes": [[1.0, 2.0], [2.0, 1.0]],
                                                    "change_leads_s": [1.0]}})
    assert config.proposed.speed_changes == ((1.0, 2.0), (2.0, 1.0))
    assert config.proposed.change_leads_s == (1.0,)


# --- bad input --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("ratios", "delays", "length", "match"),
    [
        ((0.5,), (0,), 140, r"augment.proposed.speed_ratios: speed ratio 0.5 < 1 is not allowed"),
        ((200.0,), (0,), 140, r"augment.proposed.speed_ratios: speed ratio 200 leaves 1 of 140 steps"),
        ((1.0,), (-140,), 140, r"augment.proposed.delay_steps: delay -140 trims 140 steps"),
        ((1.0, 1.0), (0,), 140, r"augment.proposed.speed_ratios: duplicate entry 1.0"),
        ((1.5, 1.50), (0,), 140, r"augment.proposed.speed_ratios: duplicate entry"),
        ((1.0,), (0, 5, 0), 140, r"augment.proposed.delay_steps: duplicate entry 0"),
        ((1.0,), (2.5,), 140, r"augment.proposed.delay_steps: delays must be integers"),
        ((), (0,), 140, r"augment.proposed.speed_ratios: must list at least one"),
        ((1.0,), (0,), 100, r"augment.length: target length 100 is shorter than a sequence of 140"),
        ((float("nan"),), (0,), 140, r"augment.proposed.speed_ratios: speed ratio must be a finite number"),
        (("fast",), (0,), 140, r"augment.proposed.speed_ratios: speed ratio must be a number"),
    ],
)
def test_bad_grids_name_the_config_key(ratios, delays, length, match):
    with pytest.raises(ConfigError, match=match):
        augmentation_grid([140], ratios, delays, length, key="augment.proposed")


def test_empty_source_set():
    with pytest.raises(ConfigError, match="augment.test: the source set is empty"):
        augmentation_grid([], (1.0,), (0,), 140, key="augment.test")


def test_config_from_dict_defaults_match_the_paper_and_the_yaml():
    import yaml
    from omegaconf import OmegaConf

    conf = Path(__file__).parents[2] / "conf"
    paths = yaml.safe_load((conf / "config.yaml").read_text())["paths"]
    node = OmegaConf.create({"paths": paths, "augment": yaml.safe_load((conf / "augment" / "default.yaml").read_text())})
    config = augment_config_from_dict(OmegaConf.to_container(node.augment, resolve=True))
    assert (config.input_dir, config.output_dir) == ("data/raw", "data/datasets")
    assert config.figure == "reports/figures/augmentation.png"
    assert config == AugmentConfig()
    assert config.proposed == DatasetSpec("slow", (1.0, 1.5, 2.0), (0, 10, 20))
    assert config.conventional == DatasetSpec("manual", (1.0,), (0,))
    assert config.test == DatasetSpec("slow", (1.25, 1.75), (5, 15))
    assert config.length == 140


def test_config_from_dict_rejects_unknown_keys():
    with pytest.raises(ConfigError, match=r"augment: unknown keys \['lenght'\]"):
        augment_config_from_dict({"lenght": 140})
    with pytest.raises(ConfigError, match=r"augment.proposed: unknown keys \['ratios'\]"):
        augment_config_from_dict({"proposed": {"source": "slow", "ratios": [1.0]}})
    with pytest.raises(ConfigError, match=r"augment.test.speed_ratios: must be a list"):
        augment_config_from_dict({"test": {"source": "slow", "speed_ratios": 1.5}})


# --- joint timing (this project's option) ----------------------------------------------------


def test_joint_timing_after_the_previous_command():
    steps = np.array([0, 0, 0, 2, 4, 6, 8, 8, 8])  # a delay of 2, ratio 2, end padding of 2
    mask = np.array([True] * 7 + [False] * 2)
    assert joint_steps(steps).tolist() == steps.tolist()  # the paper: the kept steps' joints
    # one source step after the previous kept step; a delay's copies, and the padding, repeat
    assert joint_steps(steps, "after_previous_command", mask).tolist() == [0, 0, 0, 1, 3, 5, 7, 7, 7]
    ratio_one = np.arange(6)
    assert joint_steps(ratio_one, "after_previous_command").tolist() == ratio_one.tolist()  # unchanged at ratio 1
    three_halves = speed_indices(9, 1.5)  # 0 1 3 4 6 7
    assert joint_steps(three_halves, "after_previous_command").tolist() == [0, 1, 2, 4, 5, 7]
    with pytest.raises(ConfigError, match="augment.joint_timing: 'late'"):
        joint_steps(steps, "late")
