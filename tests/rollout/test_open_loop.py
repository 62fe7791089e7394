"""The open-loop replay's conditions: each augmented sequence is replayed at the belt it was made for."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from movgrasp.data.augmentation import AugmentConfig, DatasetSpec
from movgrasp.data.building import build_datasets
from movgrasp.data.episode import Episode, write_episode
from movgrasp.rollout.open_loop import replay_specs


def _episode(steps: int, lane: str) -> Episode:
    t = np.arange(steps)
    joints = np.repeat(t[:, None].astype(np.float32), 5, axis=1)
    commands = joints.copy()
    commands[:, 4] = np.where(t < 20, 0.017, -0.010)  # closes at step 20
    return Episode(images=np.zeros((steps, 64, 128, 3), np.uint8), joints=joints, commands=commands,
                   timestamps=t / 10.0, meta={"source": "sim", "lane": lane, "fps": 10, "belt_rpm": 50.0,
                                              "delay_steps": 2, "seed": 7})


def test_fixed_and_speed_change_sequences_get_their_belt(tmp_path):
    for folder in ("slow", "manual"):
        (tmp_path / folder).mkdir()
        write_episode(tmp_path / folder / "a.npz", _episode(60, "C"))
    spec = DatasetSpec("slow", (1.0, 2.0), (0, 5), speed_changes=((1.0, 2.0),), change_leads_s=(0.5,))
    config = AugmentConfig(proposed=spec, test=DatasetSpec("slow"), length=60, input_dir=str(tmp_path), figure=None)
    ds = build_datasets(config)["proposed"]
    specs = replay_specs(ds)
    assert [(s.rpm, s.rpm_to, s.delay_steps) for s in specs] == [
        (50.0, None, 2), (50.0, None, 7), (100.0, None, 2), (100.0, None, 7), (50.0, 100.0, 2), (50.0, 100.0, 7)]
    fixed = specs[2].profile()
    assert (fixed.kind, fixed.rpm_at(0.0), fixed.rpm_at(5.0)) == ("fixed", 100.0, 100.0)
    # 0.5 belt seconds before the grasp at source step 20: the change at step 15 (1.5 s), 2.0 s with 5 steps of delay
    for s, at in ((specs[4], 1.5), (specs[5], 2.0)):
        profile = s.profile()
        assert profile.kind == "step" and s.change_s == at
        assert (profile.rpm_at(at - 0.05), profile.rpm_at(at + 0.05)) == (50.0, 100.0)


def test_replay_config_parses_the_committed_defaults_and_names_bad_keys():
    import pytest
    import yaml

    from movgrasp.errors import ConfigError
    from movgrasp.rollout.open_loop import ReplayConfig

    committed = yaml.safe_load(open(Path(__file__).resolve().parents[2] / "conf/replay/default.yaml"))
    assert ReplayConfig.from_mapping(committed) == ReplayConfig()
    assert ReplayConfig.from_mapping({"datasets": ["proposed"], "limit": 2}).datasets == ("proposed",)
    for bad, key in [({"limt": 1}, "replay: unknown keys"), ({"limit": 0}, "replay.limit"), ({"limit": True}, "replay.limit"),
                     ({"datasets": []}, "replay.datasets"), ({"datasets": ["a/b"]}, "replay.datasets"),
                     ({"seed_base": -1}, "replay.seed_base"), ({"seed_base": 1.5}, "replay.seed_base")]:
        with pytest.raises(ConfigError, match=key):
            ReplayConfig.from_mapping(bad)
