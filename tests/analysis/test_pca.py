import numpy as np
import pytest

from movgrasp.analysis.pca import ProbeConfig, chance_level, pca_states, probe_accuracy, silhouette_by, summarise_states
from movgrasp.errors import DataFormatError

from .synthetic import structured_states


def _linear_in_speed(n_per=2, steps=6, dim=16, seed=0):
    rng = np.random.default_rng(seed)
    speeds = np.repeat([1.0, 1.5, 2.0], 3 * n_per)
    lanes = np.tile(np.repeat(["A", "C", "E"], n_per), 3)
    direction = rng.normal(size=dim)
    states = speeds[:, None, None] * direction[None, None, :] + 0.05 * rng.normal(size=(len(speeds), steps, dim))
    return states, speeds, lanes


def test_probe_finds_linear_speed():
    states, speeds, lanes = _linear_in_speed()
    for cv in ("grouped", "stratified"):
        acc = probe_accuracy(states, speeds, lanes, cfg=ProbeConfig(cv=cv))
        assert acc.shape == (6,) and np.all(acc >= 0.95)
    # The states carry no lane information: lane probe near chance.
    states, speeds, lanes = _linear_in_speed(n_per=4, steps=12)
    lane_acc = probe_accuracy(states, lanes, speeds)
    assert abs(np.nanmean(lane_acc) - 1 / 3) < 0.12


def test_probe_random_states_near_chance():
    rng = np.random.default_rng(1)
    speeds = np.repeat([0, 1, 2], 30)
    lanes = np.tile(np.repeat([0, 1, 2], 10), 3)
    states = rng.normal(size=(90, 12, 8))
    acc = probe_accuracy(states, speeds, lanes, cfg=ProbeConfig(classifier="ridge"))
    assert abs(np.nanmean(acc) - chance_level(speeds)) < 0.06
    acc = probe_accuracy(states[:, :4], speeds, lanes)
    assert abs(np.nanmean(acc) - chance_level(speeds)) < 0.06
    assert chance_level(speeds) == pytest.approx(1 / 3)


def test_probe_ridge_two_speeds():
    # One-vs-all ridge cannot isolate a middle class on a line (masking), so it is tested on two.
    states, speeds, lanes = _linear_in_speed(steps=4)
    keep = speeds != 1.5
    acc = probe_accuracy(states[keep], speeds[keep], lanes[keep], cfg=ProbeConfig(classifier="ridge"))
    assert np.all(acc >= 0.95)


def test_probe_respects_mask():
    states, speeds, lanes = _linear_in_speed(steps=10)
    mask = np.ones(states.shape[:2], dtype=bool)
    mask[speeds == 2.0, 5:] = False  # the fastest pattern ends early
    acc = probe_accuracy(states, speeds, lanes, mask=mask)
    assert np.all(acc[:5] >= 0.95) and np.isnan(acc[5:]).all()


def test_silhouette_orders_structure():
    structured, speed, lane = structured_states(speed_weight=1.0, lane_weight=0.0)
    assert silhouette_by(structured, speed) > silhouette_by(structured, lane)
    rng = np.random.default_rng(0)
    assert abs(silhouette_by(rng.normal(size=(9, 50, 10)), speed)) < 0.05


def test_pca_shapes_and_variance():
    states, speed, lane = structured_states()
    mask = np.ones(states.shape[:2], dtype=bool)
    mask[-3:, 70:] = False
    result = pca_states(states, mask, 3)
    assert result.projected.shape == (9, 140, 3)
    assert np.isnan(result.projected[-1, 70:]).all() and np.isfinite(result.projected[0]).all()
    assert np.all(np.diff(result.explained_variance_ratio) <= 0) and result.explained_variance_ratio.sum() <= 1 + 1e-9
    # A rank-2 signal is captured fully by 2 components.
    rng = np.random.default_rng(0)
    low_rank = rng.normal(size=(5, 30, 2)) @ rng.normal(size=(2, 12))
    assert pca_states(low_rank, n_components=3).explained_variance_ratio[:2].sum() == pytest.approx(1.0)


def test_summary_and_bad_shapes():
    states, speed, lane = structured_states(steps=30)
    summary = summarise_states(states, speed, lane)
    assert summary.mean_probe_lane > 0.9 and summary.chance_lane == pytest.approx(1 / 3)
    with pytest.raises(DataFormatError, match="shape"):
        pca_states(np.zeros((3, 4)))
    with pytest.raises(DataFormatError, match="labels"):
        silhouette_by(states, speed[:3])
    bad = states.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(DataFormatError, match="NaN"):
        pca_states(bad)
