"""Object-attention checks: the object's image position, erasing it, and a policy's response."""

import numpy as np
import torch

from movgrasp.analysis.attention import (
    attention_metrics, inspect_policy, object_mask, object_readout_r2, object_x, without_object,
)
from movgrasp.models import Policy

from .synthetic import camera_frames, write_tiny_checkpoint


def test_object_x_follows_the_red_object_and_erasing_removes_it():
    images = camera_frames(steps=40, grasp_step=60)  # the object moves right 2 px per step
    x = object_x(images)
    assert np.all(np.diff(x) > 0) and x[0] < 0.05 and 0.5 < x[-1] < 0.7
    erased = without_object(images)
    assert object_mask(images).sum() > 0 and object_mask(erased).sum() == 0
    assert np.isnan(object_x(erased)).all()
    assert np.array_equal(erased[~object_mask(images)], images[~object_mask(images)])  # nothing else painted


def test_a_policy_blind_to_the_object_scores_zero_and_a_seeing_one_does_not(tmp_path):
    path = tmp_path / "tiny.ckpt"
    write_tiny_checkpoint(path, "lstm", "proposed", 0)
    policy = Policy.from_checkpoint(path)
    images = camera_frames(steps=30)
    joints = np.zeros((30, 5), np.float32)
    seeing = inspect_policy(policy, images, joints)
    assert seeing.keypoint_correlation.shape == (4,)
    assert seeing.object_sensitivity_rad > 0
    # The same policy with its first convolution zeroed sees a constant image: blind.
    with torch.no_grad():
        first = policy.model.encoder.convs.layers[0]
        first.weight.zero_()
    blind = inspect_policy(policy, images, joints)
    assert blind.object_sensitivity_rad == 0.0 and blind.tracking_keypoints == 0


def test_object_readout_r2_is_one_for_a_linear_feature_and_nan_without_enough_frames():
    x = np.linspace(0.1, 0.9, 30)
    features = np.column_stack([3 * x + 1, np.cos(np.arange(30))])
    assert abs(object_readout_r2(features, x) - 1.0) < 1e-12
    unrelated = np.column_stack([np.sin(7 * np.arange(30.0))])
    assert object_readout_r2(unrelated, x) < 0.5
    target = np.full(30, np.nan)
    target[:2] = 0.5
    assert np.isnan(object_readout_r2(features, target))


def test_attention_metrics_per_demonstration_and_pooled(tmp_path):
    path = tmp_path / "tiny.ckpt"
    write_tiny_checkpoint(path, "lstm", "proposed", 0)
    policy = Policy.from_checkpoint(path)
    demos = {name: (camera_frames(steps=30, lane=lane), np.zeros((30, 5), np.float32)) for name, lane in (("A", 0), ("E", 4))}
    metrics = attention_metrics(policy, demos)
    assert set(metrics["demonstrations"]) == {"A", "E"}
    single = inspect_policy(policy, *demos["A"])
    assert metrics["demonstrations"]["A"]["object_sensitivity_rad"] == single.object_sensitivity_rad
    assert metrics["min_tracking_keypoints"] == min(v["tracking_keypoints"] for v in metrics["demonstrations"].values())
    assert 0.0 <= metrics["object_x_r2"] <= 1.0
    assert attention_metrics(policy, {}) == {}
