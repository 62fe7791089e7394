"""Limits: absurd sizes are refused from the file headers before any allocation, and a
policy that returns NaN stops only its own trial, which is labelled ``nan_action``."""

from __future__ import annotations

import io
import tracemalloc
import zipfile

import numpy as np
import pytest
import yaml

from movgrasp.data.dataset import KEYS as DATASET_KEYS
from movgrasp.data.dataset import load_dataset
from movgrasp.data.episode import MAX_STEPS, read_episode
from movgrasp.errors import DataFormatError

#: Far below what any of the claimed arrays would take.
PEAK_BYTES = 8 * 2**20


def _hostile(path, members: dict[str, tuple[tuple[int, ...], str]]):
    """An npz of npy headers claiming ``shape``/``dtype`` with 64 bytes of data each (a few hundred bytes)."""
    with zipfile.ZipFile(path, "w") as archive:
        for name, (shape, dtype) in members.items():
            head = io.BytesIO()
            np.lib.format.write_array_header_1_0(
                head, {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)), "fortran_order": False, "shape": shape})
            archive.writestr(f"{name}.npy", head.getvalue() + b"\0" * 64)
    return path


def _episode_claiming(images_shape, steps=None):
    t = images_shape[0] if steps is None else steps
    return {"images": (images_shape, "u1"), "joints": ((t, 5), "<f4"), "commands": ((t, 5), "<f4"),
            "timestamps": ((t,), "<f8"), "meta": ((), "<U2")}


def _refused_without_allocating(reader, path, match):
    tracemalloc.start()
    try:
        with pytest.raises(DataFormatError, match=match) as err:
            reader(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < PEAK_BYTES, f"{peak} bytes allocated"
    assert str(path) in str(err.value)
    assert path.stat().st_size < 4096


def test_billion_step_header_is_refused_before_allocating(tmp_path):
    """A header claiming 10^9 steps (24 TB of images) on a file of a few hundred bytes."""
    path = _hostile(tmp_path / "huge.npz", _episode_claiming((10**9, 64, 128, 3)))
    _refused_without_allocating(read_episode, path, f"key 'images' has 1000000000 steps; at most {MAX_STEPS}")


def test_just_over_max_steps_is_refused_before_allocating(tmp_path):
    """MAX_STEPS + 1 steps (150 MB, an allocation that would succeed) is still never allocated."""
    path = _hostile(tmp_path / "long.npz", _episode_claiming((MAX_STEPS + 1, 64, 128, 3)))
    _refused_without_allocating(read_episode, path, "at most")


def test_huge_frame_header_is_refused_before_allocating(tmp_path):
    """Few steps but enormous frames: the header claims more data than the file holds."""
    path = _hostile(tmp_path / "wide.npz", _episode_claiming((2, 100_000, 100_000, 3)))
    _refused_without_allocating(read_episode, path, "key 'images' declares .* refused before loading")


def test_huge_dataset_header_is_refused_before_allocating(tmp_path):
    members = {key: ((2,), "u1") for key in DATASET_KEYS}
    members["frames"] = ((10**6, 640, 128, 3), "u1")
    path = _hostile(tmp_path / "dataset.npz", members)
    _refused_without_allocating(load_dataset, path, "key 'frames' declares .* refused before loading")


class NaNFirstRow:
    """Holds still; row 0 of each batch returns NaN from step 3 on, the others never do."""

    start = 3  # NaN from this step on

    def reset(self, batch_size=1):
        self.t, self.home = 0, None

    def step(self, image, joints):
        joints = np.asarray(joints, dtype=np.float32)
        if self.home is None:
            self.home = joints.copy()
        self.t += 1
        out = self.home.copy()
        if self.t > self.start:
            out.reshape(-1, out.shape[-1])[0] = np.nan
        return out


class NaNFromTheStart(NaNFirstRow):
    start = 0


@pytest.mark.parametrize("policy", [NaNFirstRow, NaNFromTheStart], ids=["nan-at-step-3", "nan-at-step-0"])
def test_nan_policy_stops_its_trial_labels_it_and_the_grid_goes_on(tmp_path, policy):
    """End to end through ``evaluate_policy`` (the loop-level proof is
    tests/rollout/test_loop.py::test_nan_command_stops_the_trial_unsent). A trial that
    stops before its first step still gets its row (nothing measured is left empty)."""
    from pathlib import Path

    from movgrasp.analysis.trials import read_trials
    from movgrasp.rollout.eval_config import RunInfo, eval_config_from_mapping
    from movgrasp.rollout.evaluation import evaluate_policy
    from movgrasp.world import WorldConfig

    raw = yaml.safe_load((Path(__file__).parents[2] / "conf" / "eval" / "default.yaml").read_text())
    raw.pop("checkpoint")
    raw.update(workers=0, batch_size=2, record_images=False, run_tasks=["table1"])
    raw["tasks"]["table1"].update(conditions=["fixed-50"], lanes=["A", "B", "C"], trials=1, episode_steps=12)
    cfg = eval_config_from_mapping(raw)
    evaluate_policy(None, tmp_path / "out", cfg, WorldConfig(), RunInfo("proposed", "scripted", 0),
                    policy_factory=policy)
    trials = read_trials(tmp_path / "out" / "trials.csv")
    assert len(trials) == 3  # every trial of the grid has its row
    nan_rows = trials[trials["failure"] == "nan_action"]
    assert len(nan_rows) == 2  # row 0 of each of the two batches
    assert (nan_rows["success"] == 0).all() and (nan_rows["episode_time"] < 1.2).all()
    assert ((nan_rows["episode_time"] == 0) == (policy is NaNFromTheStart)).all()
    others = trials[trials["failure"] != "nan_action"]
    assert len(others) == 1 and others["episode_time"].iloc[0] == pytest.approx(1.2)
