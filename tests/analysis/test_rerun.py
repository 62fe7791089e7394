"""Rerun recordings (movgrasp.analysis.rerun, eval.record=rerun), read back with the Rerun SDK."""

from __future__ import annotations

import collections
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from movgrasp.analysis import rerun as recording
from movgrasp.data.episode import Episode, write_episode
from movgrasp.errors import ConfigError
from movgrasp.io import save_npz

from .synthetic import camera_frames, write_tiny_checkpoint

rr = pytest.importorskip("rerun", reason="the 'rerun' extra is not installed (make setup installs it)")

JOINT_ENTITIES = [f"/{group}/{name}" for group in ("joints", "commands") for name in recording.JOINT_NAMES]


def read_back(path: Path) -> tuple[dict[str, int], dict[str, list[str]], list[str]]:
    """Rows per entity, the texts logged at ``/events`` and the recording's timelines, via the SDK's RRD reader."""
    from rerun.chunk import RrdReader

    store = RrdReader(path).store()
    rows: dict[str, int] = collections.Counter()
    texts: dict[str, list[str]] = collections.defaultdict(list)
    for chunk in store.stream().to_chunks():
        rows[chunk.entity_path] += chunk.num_rows
        if chunk.entity_path == "/events":
            batch = chunk.to_record_batch()
            column = next(name for name in batch.schema.names if name.endswith("TextLog:text"))
            texts["/events"] += [str(v) for values in batch.column(column).to_pylist() for v in values]
    timelines = sorted({str(c).split(":", 1)[1].rstrip(")") for c in store.schema().index_columns()})
    return dict(rows), texts, timelines


def raw_log(path: Path, steps: int = 30) -> Episode:
    rng = np.random.default_rng(0)
    episode = Episode(
        images=camera_frames(steps=steps, grasp_step=20), joints=rng.standard_normal((steps, 5)).astype(np.float32),
        commands=rng.standard_normal((steps, 5)).astype(np.float32), timestamps=np.arange(steps) * 0.1,
        meta={"source": "sim", "set": "slow", "lane": "C", "belt_rpm": 50.0, "fps": 10.0,
              "belt_profile": {"kind": "step", "name": "step", "times_s": [0.0, 1.5], "rpms": [50.0, 100.0]}},
    )
    write_episode(path, episode)
    return episode


def test_raw_log_recording(tmp_path: Path, capsys):
    log = raw_log(tmp_path / "slow_00_C.npz")
    assert recording.main([str(tmp_path / "slow_00_C.npz")]) == 0
    rows, texts, timelines = read_back(tmp_path / "slow_00_C.rrd")
    assert timelines == ["step", "time"]
    for entity in ("/camera/image", "/belt/rpm", *JOINT_ENTITIES):
        assert rows[entity] == log.length, entity
    assert 0 < rows["/camera/image/object"] <= log.length  # the red object, on the frames it is visible
    assert rows["/meta"] == 1 and texts["/events"] == ["demonstration: source sim set slow lane C belt_rpm 50.0"]
    assert "/camera/image/keypoints" not in rows and "/object/position/x" not in rows  # a log has neither


def test_belt_speed_follows_the_logged_profile():
    time = np.arange(30) * 0.1
    rpm = recording._belt_rpm_of({"belt_profile": {"times_s": [0.0, 1.5], "rpms": [50.0, 100.0]}}, time)
    assert np.array_equal(rpm, np.where(time < 1.5, 50.0, 100.0))
    assert np.array_equal(recording._belt_rpm_of({"belt_rpm": 68.0}, time), np.full(30, 68.0))
    assert recording._belt_rpm_of({}, time) is None


def test_rollout_npz_recording_logs_the_failure_label(tmp_path: Path):
    images = camera_frames(steps=25)
    meta = {"task": "table1", "condition": "fixed-100", "lane": "B", "success": False, "failure": "late"}
    save_npz(tmp_path / "table1-failure.npz", images=images, meta=np.array(json.dumps(meta)))
    assert recording.main([str(tmp_path / "table1-failure.npz"), "--out", str(tmp_path / "x.rrd")]) == 0
    rows, texts, _ = read_back(tmp_path / "x.rrd")
    assert rows["/camera/image"] == 25 and texts["/events"] == ["failure: late"]


def test_checkpoint_and_log_recording_draws_keypoints_and_the_policy(tmp_path: Path):
    log = raw_log(tmp_path / "demo.npz", steps=20)
    write_tiny_checkpoint(tmp_path / "tiny.ckpt", "lstm", "proposed", 0)  # 4 keypoints
    assert recording.main([str(tmp_path / "tiny.ckpt"), str(tmp_path / "demo.npz"), "--out", str(tmp_path / "p.rrd")]) == 0
    rows, _, _ = read_back(tmp_path / "p.rrd")
    assert rows["/camera/image/keypoints"] == log.length
    for name in recording.JOINT_NAMES:
        assert rows[f"/policy/{name}"] == log.length
    from movgrasp.models import Policy

    keypoints = recording.policy_keypoints(Policy.from_checkpoint(tmp_path / "tiny.ckpt"), log.images)
    assert keypoints.shape == (20, 4, 2)
    assert (keypoints >= 0).all() and (keypoints[..., 0] <= 127).all() and (keypoints[..., 1] <= 63).all()


@pytest.mark.parametrize("argv, message", [
    (["nothing.npz"], "nothing.npz: no such file"),
    (["a.npz", "b.npz"], "give a raw log, a rollout npz, or a checkpoint and a raw log"),
    (["broken.npz"], "neither a checkpoint"),
])
def test_bad_inputs_are_one_line(tmp_path: Path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    raw_log(tmp_path / "a.npz", steps=5)
    raw_log(tmp_path / "b.npz", steps=5)
    (tmp_path / "broken.npz").write_bytes(b"not a zip")
    assert recording.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("movgrasp rerun: error: ") and message in err
    assert not list(tmp_path.glob("*.rrd"))


# --------------------------------------------------------------------------- eval.record


CONF = Path(__file__).resolve().parents[2] / "conf" / "eval" / "default.yaml"


def tiny_eval_conf(**changes) -> dict:
    raw = yaml.safe_load(CONF.read_text())
    raw.pop("checkpoint")
    raw.update(workers=0, batch_size=2, run_tasks=["table1"])
    raw["tasks"]["table1"].update(conditions=["fixed-100"], lanes=["C"], trials=2, episode_steps=60)
    raw.update(changes)
    return raw


def test_record_defaults_to_none_and_leaves_the_fingerprint_alone():
    from movgrasp.rollout.eval_config import eval_config_from_mapping

    cfg = eval_config_from_mapping(tiny_eval_conf())
    assert cfg.media.record == "none" and "record" not in cfg.to_dict()["media"]
    assert eval_config_from_mapping(tiny_eval_conf(record="rerun")).to_dict()["media"]["record"] == "rerun"


@pytest.mark.parametrize("changes, message", [
    ({"record": "mcap"}, "eval.record: 'mcap' (allowed: none, rerun)"),
    ({"record": "rerun", "record_images": False}, "set eval.record_images=true"),
])
def test_bad_record_option_names_the_key(changes, message):
    from movgrasp.rollout.eval_config import eval_config_from_mapping

    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        eval_config_from_mapping(tiny_eval_conf(**changes))


def test_evaluate_with_record_rerun_writes_the_videos_trials_as_recordings(tmp_path: Path):
    from movgrasp.rollout.eval_config import RunInfo, eval_config_from_mapping
    from movgrasp.rollout.evaluation import evaluate_policy
    from movgrasp.rollout.policy_sources import IdealPolicy
    from movgrasp.world import WorldConfig

    run = RunInfo("proposed", "ideal", 0)
    plain = evaluate_policy(None, tmp_path / "plain", eval_config_from_mapping(tiny_eval_conf()), WorldConfig(), run,
                            policy_factory=IdealPolicy)
    recorded = evaluate_policy(None, tmp_path / "rec", eval_config_from_mapping(tiny_eval_conf(record="rerun")),
                               WorldConfig(), run, policy_factory=IdealPolicy)
    assert not (tmp_path / "plain" / "recordings").exists() and plain.recordings == []
    # The option adds files and changes nothing else.
    assert (tmp_path / "plain" / "trials.csv").read_bytes() == (tmp_path / "rec" / "trials.csv").read_bytes()
    assert [p.name for p in plain.videos] == [p.name for p in recorded.videos]
    assert recorded.recordings and [p.stem for p in recorded.recordings] == [p.stem for p in recorded.videos]
    for rrd, npz in zip(recorded.recordings, recorded.rollouts):
        with np.load(npz, allow_pickle=False) as data:
            steps, meta = len(data["images"]), json.loads(str(data["meta"]))
        rows, texts, _ = read_back(rrd)
        for entity in ("/camera/image", "/belt/rpm", "/gripper/opening", "/object/position/x", "/object/position/z",
                       *JOINT_ENTITIES):
            assert rows[entity] == steps, (rrd.name, entity)
        assert texts["/events"] == ["success" if meta["success"] else f"failure: {meta['failure']}"]


def scalars(path: Path, entity: str) -> list[float]:
    from rerun.chunk import RrdReader

    values = []
    for chunk in RrdReader(path).store().stream().to_chunks():
        if chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            column = next(name for name in batch.schema.names if name.endswith("Scalars:scalars"))
            values += [v for row in batch.column(column).to_pylist() for v in row]
    return values


class _Interrupt(Exception):
    pass


def test_recordings_survive_an_interrupted_and_resumed_run(tmp_path: Path):
    """The trials' traces go through .partial/: a resumed run writes the same recordings."""
    from movgrasp.rollout.eval_config import RunInfo, eval_config_from_mapping
    from movgrasp.rollout.evaluation import evaluate_policy
    from movgrasp.rollout.policy_sources import IdealPolicy
    from movgrasp.world import WorldConfig

    cfg = eval_config_from_mapping(tiny_eval_conf(record="rerun", batch_size=1))
    run = RunInfo("proposed", "ideal", 0)
    whole = evaluate_policy(None, tmp_path / "a", cfg, WorldConfig(), run, policy_factory=IdealPolicy)

    def stop_after_first_batch(n):
        if n:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        evaluate_policy(None, tmp_path / "b", cfg, WorldConfig(), run, policy_factory=IdealPolicy, progress=stop_after_first_batch)
    resumed = evaluate_policy(None, tmp_path / "b", cfg, WorldConfig(), run, policy_factory=IdealPolicy)
    assert resumed.batches_resumed == 1
    assert [p.name for p in resumed.recordings] == [p.name for p in whole.recordings] != []
    for a, b in zip(whole.recordings, resumed.recordings):
        assert read_back(a)[:2] == read_back(b)[:2]
        for entity in ("/joints/j2", "/commands/gripper", "/object/position/x", "/belt/rpm"):
            assert scalars(a, entity) == scalars(b, entity)
