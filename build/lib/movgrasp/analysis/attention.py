"""Does a policy look at the object? Two checks on a demonstration, without the twin.

A policy that grasps a moving object must start its reach from what the camera shows.
Teacher-forced on a demonstration, a model can instead follow the recorded joints (they
reveal when the reach began) and time everything else from its own state; closed loop,
such a model then reaches at the wrong time. Two measurements tell the two apart:

- **keypoint tracking**: for a keypoint encoder, the correlation over the frames in which
  the object is visible between each keypoint's image x and the object's (the centroid
  of its red pixels: the taught object is red, as in the paper). A keypoint that follows
  the object has a correlation near 1; a keypoint stuck on a border or on the arm does not.
- **object read-out**: for any encoder, the R² of a least-squares linear read-out of
  the object's image x from the features f_t, over the frames in which it is visible.
- **object sensitivity**: the policy is run teacher-forced twice over the demonstration,
  once on the real frames and once with the object's pixels painted the belt's colour.
  The mean absolute difference of the predicted commands (j1..j4 [rad]) is ~0 for a
  policy that ignores the object.

    python -m movgrasp.analysis.attention models/proposed-lstm-s0/best.ckpt data/raw/slow/slow_01_C_050rpm_d00.npz

The ``train`` stage writes :func:`attention_metrics` over the taught lanes' slow
demonstrations into ``models/<run>/metrics.json``: a screen that costs no closed loop.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from movgrasp.vocabulary import MIN_OBJECT_PIXELS as MIN_PIXELS  # frames with fewer red pixels do not count
from movgrasp.vocabulary import RED_MARGIN


def object_mask(images: np.ndarray, margin: int = RED_MARGIN) -> np.ndarray:
    """bool [T, H, W]: pixels of the red object in uint8 RGB frames [T, H, W, 3]."""
    return images[..., 0].astype(np.int16) - images[..., 1].astype(np.int16) > margin


def object_x(images: np.ndarray) -> np.ndarray:
    """float [T]: the object's centroid x in [0, 1] per frame (NaN when it is not visible)."""
    mask = object_mask(images)
    counts = mask.sum(axis=(1, 2))
    cols = np.linspace(0.0, 1.0, images.shape[2])
    with np.errstate(invalid="ignore", divide="ignore"):
        x = (mask.sum(axis=1) * cols).sum(axis=1) / counts
    return np.where(counts >= MIN_PIXELS, x, np.nan)


def without_object(images: np.ndarray) -> np.ndarray:
    """The frames with the object's pixels painted the belt's median colour."""
    mask = object_mask(images)
    painted = images.copy()
    belt = np.median(images[0][~mask[0]].reshape(-1, 3), axis=0).astype(np.uint8)
    painted[mask] = belt
    return painted


@dataclass(frozen=True)
class AttentionReport:
    keypoint_correlation: np.ndarray | None  # [K] per keypoint (None for a non-keypoint encoder)
    object_sensitivity_rad: float            # mean |command(real) - command(no object)| over j1..j4

    @property
    def tracking_keypoints(self) -> int:
        """Keypoints whose x follows the object's (correlation > 0.9)."""
        if self.keypoint_correlation is None:
            return 0
        return int(np.sum(np.nan_to_num(self.keypoint_correlation) > 0.9))


def _features(policy, images: np.ndarray) -> np.ndarray:
    """float [T, E]: the policy's image features f_t of uint8 frames [T, H, W, 3]."""
    import torch

    from movgrasp.models.encoders import image_input

    with torch.inference_mode():
        frames = image_input(torch.from_numpy(np.ascontiguousarray(images)))
        return policy.model.encode(frames).numpy().astype(np.float64)


def object_readout_r2(features: np.ndarray, target: np.ndarray) -> float:
    """R² of the least-squares affine read-out of ``target`` [T] from ``features`` [T, E] (NaN rows skipped)."""
    seen = ~np.isnan(target)
    if seen.sum() <= features.shape[1] + 1:
        return float("nan")
    design = np.column_stack([features[seen], np.ones(int(seen.sum()))])
    coef, *_ = np.linalg.lstsq(design, target[seen], rcond=None)
    residual = float(((design @ coef - target[seen]) ** 2).sum())
    total = float(((target[seen] - target[seen].mean()) ** 2).sum())
    return 1.0 - residual / total if total > 0 else float("nan")


def attention_metrics(policy, demonstrations: dict[str, tuple[np.ndarray, np.ndarray]]) -> dict:
    """The attention figures over named demonstrations {name: (images, joints)}.

    Per demonstration: keypoints tracking the object and object sensitivity; pooled over
    all: the object read-out R² and the least tracking keypoints / mean sensitivity.
    """
    per: dict[str, dict[str, float | int]] = {}
    features, targets = [], []
    for name, (images, joints) in sorted(demonstrations.items()):
        report = inspect_policy(policy, images, joints)
        per[name] = {"tracking_keypoints": report.tracking_keypoints, "object_sensitivity_rad": report.object_sensitivity_rad}
        features.append(_features(policy, images))
        targets.append(object_x(images))
    if not per:
        return {}
    r2 = object_readout_r2(np.concatenate(features), np.concatenate(targets))
    return {
        "demonstrations": per,
        "min_tracking_keypoints": int(min(v["tracking_keypoints"] for v in per.values())),
        "mean_object_sensitivity_rad": float(np.mean([v["object_sensitivity_rad"] for v in per.values()])),
        "object_x_r2": None if np.isnan(r2) else float(r2),
    }


def _teacher_forced(policy, images: np.ndarray, joints: np.ndarray) -> np.ndarray:
    policy.reset(1)
    return np.stack([policy.step(images[t], joints[t]) for t in range(len(images))])


def inspect_policy(policy, images: np.ndarray, joints: np.ndarray) -> AttentionReport:
    """Both measurements for ``policy`` (a :class:`movgrasp.models.Policy`) on one demonstration."""
    correlation = None
    encoder = getattr(policy.model, "encoder", None)
    if encoder is not None and hasattr(encoder, "keypoint_maps"):
        keypoints = _features(policy, images).reshape(len(images), -1, 2)[..., 0]  # [T, K] image x
        target = object_x(images)
        seen = ~np.isnan(target)
        correlation = np.full(keypoints.shape[1], np.nan)
        if seen.sum() > 2:
            for k in range(keypoints.shape[1]):
                xs = keypoints[seen, k]
                if xs.std() > 1e-6:
                    correlation[k] = float(np.corrcoef(xs, target[seen])[0, 1])
    real = _teacher_forced(policy, images, joints)
    blind = _teacher_forced(policy, without_object(images), joints)
    return AttentionReport(correlation, float(np.abs(real - blind)[:, :4].mean()))


def main(argv: list[str] | None = None) -> int:
    from movgrasp.data.episode import read_episode
    from movgrasp.errors import MovgraspError
    from movgrasp.models import Policy

    parser = argparse.ArgumentParser(prog="python -m movgrasp.analysis.attention", description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("demonstration", type=Path, help="a raw teaching log (.npz)")
    args = parser.parse_args(argv)
    try:
        policy = Policy.from_checkpoint(args.checkpoint)
        episode = read_episode(args.demonstration)
        report = inspect_policy(policy, episode.images, episode.joints)
    except MovgraspError as exc:
        print(f"movgrasp attention: error: {exc}", file=sys.stderr)
        return 2
    if report.keypoint_correlation is not None:
        corr = " ".join("–" if np.isnan(c) else f"{c:+.2f}" for c in report.keypoint_correlation)
        print(f"keypoint x vs object x (correlation per keypoint): {corr}")
        print(f"keypoints tracking the object (> 0.9): {report.tracking_keypoints} of {len(report.keypoint_correlation)}")
    print(f"object sensitivity: {report.object_sensitivity_rad:.4f} rad mean |Δcommand| when the object is erased")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
