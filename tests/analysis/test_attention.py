"""Object-attention checks: the object's image position, erasing it, and a policy's response."""

import numpy as np
import torch

from movgrasp.analysis.attention import inspect_policy, object_mask, object_x, without_object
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
