"""The evaluate library entry on a small grid: files, resumption and bad inputs."""

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from movgrasp.analysis.trials import read_trials
from movgrasp.errors import CheckpointError, ConfigError
from movgrasp.rollout.eval_config import RunInfo, eval_config_from_mapping
from movgrasp.rollout.evaluation import evaluate_policy
from movgrasp.rollout.policy_sources import IdealPolicy
from movgrasp.vocabulary import TRIAL_COLUMNS

CONF = Path(__file__).resolve().parents[2] / "conf" / "eval" / "default.yaml"
RUN = RunInfo("proposed", "ideal", 0)


def small_conf(**changes):
    raw = yaml.safe_load(CONF.read_text())
    raw.pop("checkpoint")  # a stage-level key
    raw["workers"] = 0
    raw["batch_size"] = 2
    raw["run_tasks"] = ["table1", "untaught-objects"]
    raw["tasks"]["table1"].update(conditions=["fixed-50", "fixed-100"], lanes=["B"], trials=2)
    raw["tasks"]["untaught-objects"].update(lanes=["C"], objects=["silver_can"], trials=1, episode_steps=60)
    for key, value in changes.items():
        raw[key] = value
    return raw


def _evaluate(tmp_path, raw=None, **kw):
    cfg = eval_config_from_mapping(raw or small_conf())
    from movgrasp.world import WorldConfig

    return evaluate_policy(None, tmp_path / "out", cfg, WorldConfig(), RUN, policy_factory=IdealPolicy, **kw)


def test_small_grid_writes_every_output(tmp_path):
    result = _evaluate(tmp_path)
    out = tmp_path / "out"
    trials = read_trials(out / "trials.csv")  # the report stage's own reader accepts it
    assert list(trials.columns[: len(TRIAL_COLUMNS)]) == list(TRIAL_COLUMNS)
    assert len(trials) == 2 * 2 + 1
    assert set(trials["positions"]) == {"untaught"} | ({"taught"} if "C" in set(trials["lane"]) else set())
    assert (trials["trial_seed"] >= 100000).all() and (trials["backend"] == "sim").all()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["tasks"]["table1"]["groups"]["untaught/fixed"]["trials"] == 4
    assert set(metrics["failures"]["counts"]) == {"early", "late", "no_reach", "dropped", "knocked", "nan_action"}
    assert metrics == result.metrics
    for path in result.rollouts:
        with np.load(path, allow_pickle=False) as npz:
            meta = json.loads(str(npz["meta"]))
            assert npz["images"].dtype == np.uint8 and npz["images"].shape[1:] == (64, 128, 3)
            assert {"task", "condition", "lane", "success"} <= set(meta)
    assert all(p.suffix == ".gif" and p.stat().st_size > 0 for p in result.videos)
    assert result.videos and not (out / ".partial").exists()


class _Interrupt(Exception):
    pass


@pytest.mark.slow
def test_resumed_run_equals_an_uninterrupted_one(tmp_path):
    done = _evaluate(tmp_path / "a")
    reference = (tmp_path / "a" / "out" / "trials.csv").read_bytes()
    calls = []

    def stop_after_first(n):
        if n == 0:  # the start signal
            return
        calls.append(n)
        if len(calls) == 1:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        _evaluate(tmp_path / "b", progress=stop_after_first)
    out = tmp_path / "b" / "out"
    assert not (out / "trials.csv").exists()
    assert len(list((out / ".partial").glob("*.json"))) == 1
    resumed = _evaluate(tmp_path / "b")
    assert resumed.batches_resumed == 1 and resumed.batches_run == done.batches_run - 1
    assert (out / "trials.csv").read_bytes() == reference
    assert (out / "metrics.json").read_bytes() == (tmp_path / "a" / "out" / "metrics.json").read_bytes()


def test_missing_checkpoint_is_one_error_and_no_trials_file(tmp_path):
    from movgrasp.world import WorldConfig

    cfg = eval_config_from_mapping(small_conf())
    with pytest.raises(CheckpointError, match="nothing.ckpt: checkpoint not found"):
        evaluate_policy(tmp_path / "nothing.ckpt", tmp_path / "out", cfg, WorldConfig(), RUN)
    assert not (tmp_path / "out" / "trials.csv").exists()


@pytest.mark.parametrize("change, message", [
    ({"image_height": 32}, r"camera frames"),
    ({"joint_dim": 4}, r"has 4 joints"),
])
def test_checkpoint_that_does_not_fit_the_world_is_refused(tmp_path, change, message):
    from movgrasp.models import EncoderConfig, JointNormalizer, ModelConfig, build_model, save_checkpoint
    from movgrasp.models.checkpoint import checkpoint_meta
    from movgrasp.world import WorldConfig

    model_cfg = ModelConfig(kind="lstm", hidden_dim=4,
                            encoder=EncoderConfig(kind="keypoint", channels=[4], strides=[2], num_keypoints=2, feature_dim=4),
                            **change)
    j = model_cfg.joint_dim
    meta = checkpoint_meta(name="lstm", method="proposed", seed=0, model_config=model_cfg, train_config={},
                           joint_input="measured",
                           normalizer=JointNormalizer(np.zeros(j, np.float32), np.ones(j, np.float32)))
    path = tmp_path / "model.ckpt"
    save_checkpoint(path, build_model(model_cfg), meta)
    cfg = eval_config_from_mapping(small_conf())
    with pytest.raises(CheckpointError, match=message):
        evaluate_policy(path, tmp_path / "out", cfg, WorldConfig(), RUN)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("edit, message", [
    (lambda r: r["tasks"]["table1"].update(trials=0), "eval.tasks.table1.trials"),
    (lambda r: r.update(objects=r["objects"] + ["green_pear"]), "unknown object 'green_pear'"),
    (lambda r: r["tasks"]["table1"].update(lanes=["Z"]), "unknown name 'Z'"),
    (lambda r: r["tasks"]["table1"].update(conditions=["fixed-60.0"]), "unknown name 'fixed-60.0'"),
    (lambda r: r["tasks"]["table1"].update(conditions=["fixed-170"]), "fixed-170 is outside world.rpm_limits"),
    (lambda r: r["tasks"]["table1"].update(lanes=[0.3]), "0.3 m is outside the lanes' span world.lanes"),
    (lambda r: r.update(run_tasks=["juggling"]), "unknown name 'juggling'"),
    (lambda r: r.update(max_step_change=[0.1, 0.1]), "max_step_change"),
    (lambda r: r.update(workers=-1), "eval.workers"),
    (lambda r: r.update(video_format="avi"), "eval.video_format"),
    (lambda r: r.update(colour="red"), r"eval: unknown keys \['colour'\]"),
    (lambda r: r.update(video_fps=0), r"eval.video_fps: expected an integer >= 1, got 0"),
    (lambda r: r["labels"].update(reach_radius="abc"), r"eval.labels.reach_radius: expected a number, got 'abc'"),
    (lambda r: r["labels"].update(colour="red"), r"eval.labels: unknown keys \['colour'\]"),
    (lambda r: r["tasks"]["table1"].pop("trials"), r"eval.tasks.table1.trials: missing"),
])
def test_bad_eval_config_is_refused_before_anything_is_written(tmp_path, edit, message):
    raw = copy.deepcopy(small_conf())
    edit(raw)
    with pytest.raises(ConfigError, match=message):
        _evaluate(tmp_path, raw)
    assert not (tmp_path / "out").exists()


def test_every_configured_task_resets_the_twin(env, world):
    """The events of the robustness tasks are ones the world accepts (and do happen)."""
    from conftest import make_trial, options
    from scripted import HoldHome

    from movgrasp.rollout.loop import run_trial

    cfg = eval_config_from_mapping(small_conf(run_tasks=list(yaml.safe_load(CONF.read_text())["run_tasks"])))
    seen = set()
    for name, task in cfg.grid.tasks.items():
        for event in task.events:
            trial = make_trial(task.conditions[0], task.lanes[0], task.objects[0], event=event, task=name)
            opts = options(trial, world)
            log = run_trial(env, HoldHome(), trial.trial_seed, opts, 45)
            assert log.steps == 45
            seen.add(None if opts["event"] is None else opts["event"]["kind"])
            if event == "lane_push":
                assert opts["event"]["to_lane"] != trial.lane
                assert abs(log.info["object_pos"][-1][1] - world.lanes[opts["event"]["to_lane"]]) < 0.01
    assert seen == {None, "push", "relocate", "roll"}


def test_an_off_grid_speed_and_an_off_lane_position_evaluate(tmp_path):
    """fixed-65 at 0.158 m (between lanes B and C): the trials run and trials.csv names them."""
    import csv

    raw = small_conf(run_tasks=["table1"])
    raw["tasks"]["table1"].update(conditions=["fixed-65"], lanes=[0.158, "C"], trials=1, episode_steps=40)
    result = _evaluate(tmp_path, raw)
    with open(tmp_path / "out" / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["condition"], r["lane"], r["positions"]) for r in rows] == [
        ("fixed-65", "0.158", "untaught"), ("fixed-65", "C", "taught")]
    assert len({r["trial_seed"] for r in rows}) == 2 and result.metrics["overall"]["trials"] == 2


def test_the_twin_starts_an_object_at_a_position_in_metres(env):
    env.reset(seed=3, options={"lane": 0.158, "profile": "fixed-65"})
    assert env.lane_y == 0.158 and env.profile.rpms == (65.0,)
    env.reset(seed=3, options={"lane": "0.158"})
    assert env.lane_y == 0.158
    env.reset(seed=3, options={"lane": "C"})
    assert env.lane_y == env.config.lanes["C"]
    for bad in (0.3, "F", True):
        with pytest.raises(ConfigError, match="options.lane: .* is neither a lane"):
            env.reset(seed=3, options={"lane": bad})
