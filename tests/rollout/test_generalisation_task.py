"""The generalisation task: speeds past the paper's range, positions in metres, the model filter, seeds."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from omegaconf import OmegaConf

from movgrasp.compose import compose_params
from movgrasp.errors import ConfigError
from movgrasp.evaluate import evaluate_from_config
from movgrasp.rollout.eval_config import eval_config_from_mapping
from movgrasp.rollout.grid import build_trials, for_model
from movgrasp.vocabulary import TASKS
from movgrasp.world import BeltProfile, WorldConfig

from eval_grid import grid_from

KINDS = ["lstm", "gru", "ffn", "tdnn"]
ROOT = Path(__file__).resolve().parents[2]


def _trials(conf, model="lstm"):
    return build_trials(for_model(grid_from(conf, run_tasks=list(conf["tasks"])), model, KINDS))


def test_the_task_is_13_speeds_by_9_positions_from_lane_a_to_e(conf):
    world = WorldConfig()
    spec = grid_from(conf).tasks["generalisation"]
    assert spec.conditions == tuple(f"fixed-{rpm}" for rpm in range(30, 151, 10))
    a, e = world.lanes["A"], world.lanes["E"]
    assert [float(y) for y in spec.lanes] == pytest.approx(list(np.linspace(a, e, 9)), abs=1e-9)
    assert (spec.trials, spec.episode_steps, spec.objects, spec.models) == (2, 140, ("red_cylinder",), ("lstm",))
    gen = [t for t in _trials(conf) if t.task == "generalisation"]
    assert len(gen) == 234
    taught = sorted({t.lane for t in gen if t.positions == "taught"})
    assert taught == sorted(f"{world.lanes[lane]:g}" for lane in "ACE")


def test_its_seeds_are_pinned_and_apart_from_every_other_tasks(conf):
    trials = _trials(conf)
    gen = [t.trial_seed for t in trials if t.task == "generalisation"]
    others = {t.trial_seed for t in trials if t.task != "generalisation"}
    validation = {t.trial_seed for t in build_trials(grid_from(conf, seed_base=200000, run_tasks=["table1"]))}
    assert len(set(gen)) == len(gen) and not set(gen) & (others | validation)
    digest = hashlib.sha256(json.dumps(gen).encode()).hexdigest()[:16]
    assert (gen[0], gen[-1], digest) == (620882200000, 3023482200001, "1c83c7905ff800b7")  # fixed-30 at 0.12 m, trial 0 .. fixed-150 at 0.22 m, trial 1


def test_the_task_runs_for_lstm_runs_only(conf):
    grid = grid_from(conf)
    assert "generalisation" in for_model(grid, "lstm", KINDS).run_tasks
    for kind in ("gru", "ffn", "tdnn"):
        kept = for_model(grid, kind, KINDS)
        assert kept.run_tasks == tuple(t for t in grid.run_tasks if t != "generalisation")
        # what stays has the seeds it had: the filter only drops whole tasks
        assert build_trials(kept) == [t for t in build_trials(grid) if t.task != "generalisation"]
    raw = dict(conf, tasks=dict(conf["tasks"], generalisation=dict(conf["tasks"]["generalisation"], models=["lstmm"])))
    with pytest.raises(ConfigError, match=r"eval.tasks.generalisation.models: unknown name 'lstmm' \(allowed: lstm, gru"):
        for_model(grid_from(raw), "lstm", KINDS)


def _stage_cfg(tmp_path, model):
    raw = dict(eval_config_raw())
    raw["run_tasks"] = ["generalisation"]
    return OmegaConf.create({
        "method": "proposed", "model": model, "seed": 0, "eval": raw, "world": {},
        "models": {kind: {} for kind in KINDS},
        "paths": {"models": str(tmp_path / "models"), "results": str(tmp_path / "results")},
    })


def eval_config_raw():
    from eval_grid import load_eval_conf

    return load_eval_conf()


def test_the_evaluate_stage_applies_the_filter(tmp_path):
    with pytest.raises(ConfigError, match="eval: the selected tasks hold zero trials"):
        evaluate_from_config(_stage_cfg(tmp_path, "gru"))  # gru: generalisation is its only task, dropped
    with pytest.raises(Exception, match="proposed-lstm-s0/best.ckpt: checkpoint not found"):
        evaluate_from_config(_stage_cfg(tmp_path, "lstm"))  # lstm: kept, and on to the checkpoint


@pytest.mark.parametrize("condition, message", [
    ("fixed-170", r"eval.tasks.generalisation.conditions: fixed-170 is outside world.rpm_limits \[20, 160\]"),
    ("step-10-80", r"eval.tasks.generalisation.conditions: step-10-80 is outside world.rpm_limits"),
])
def test_speeds_past_the_twins_limits_are_refused(conf, condition, message):
    raw = dict(conf, tasks=dict(conf["tasks"], generalisation=dict(conf["tasks"]["generalisation"], conditions=[condition])))
    raw.pop("checkpoint")
    with pytest.raises(ConfigError, match=message):
        eval_config_from_mapping(raw)


def test_the_limits_are_a_world_key_apart_from_the_papers_range():
    world = WorldConfig()
    assert world.rpm_range == (50.0, 100.0) and world.rpm_limits == (20.0, 160.0)
    with pytest.raises(ConfigError, match=r"world.rpm_limits \[60, 160\] must contain world.rpm_range \[50, 100\]"):
        WorldConfig.from_dict({"rpm_limits": [60, 160]})
    assert "rpm_limits" not in world.to_dict()  # teaching logs embed to_dict(): their bytes stay
    assert WorldConfig.from_dict({"rpm_limits": [10, 200]}).to_dict()["rpm_limits"] == [10, 200]
    # random profiles still draw from the paper's range, not from the limits
    profile = BeltProfile.from_condition("random", 7, rpm_range=world.rpm_range, rpm_limits=world.rpm_limits)
    assert 50 <= min(profile.rpms) and max(profile.rpms) <= 100
    assert BeltProfile.from_condition("fixed-150", rpm_range=world.rpm_range, rpm_limits=world.rpm_limits).rpms == (150.0,)


def _ci(tmp_path, *overrides):
    params = OmegaConf.create(yaml.safe_load(compose_params(ROOT / "conf", ["experiment=ci", *overrides])))
    params.paths.results = str(tmp_path / "results")
    return params


def test_off_grid_speeds_and_an_off_lane_position_on_the_small_config(tmp_path):
    """The ceiling stage on experiment=ci: fixed-65, fixed-130 at 0.145, 0.1575 and 0.17 m in the real twin."""
    from movgrasp.analysis.trials import read_trials
    from movgrasp.ceiling import ceiling_from_config

    params = _ci(tmp_path)
    metrics = ceiling_from_config(params)
    world = WorldConfig.from_dict(OmegaConf.to_container(params.world, resolve=True))
    trials = read_trials(tmp_path / "results" / "ceiling" / "trials.csv", lanes_y=world.lanes)
    assert list(zip(trials["condition"], trials["lane"], trials["positions"])) == [
        (c, lane, p) for c in ("fixed-65", "fixed-130")
        for lane, p in (("0.145", "untaught"), ("0.1575", "untaught"), ("0.17", "taught"))]
    assert set(trials["method"]) == {"ideal"} and set(trials["task"]) == {"generalisation"}
    assert trials["trial_seed"].is_unique and metrics["tasks"]["generalisation"]["trials"] == 6
    assert (trials["episode_time"] > 0).all()
    assert TASKS.index("generalisation") == len(TASKS) - 1  # appended: the other tasks' seed indices stay


def test_a_bad_ceiling_task_list_is_one_line_naming_the_key(tmp_path, capsys):
    from movgrasp.ceiling import ceiling_from_config
    from movgrasp.stage import run_stage

    for value, fragment in (("[juggling]", "ceiling.tasks: unknown name 'juggling'"), ("[]", "ceiling.tasks: the list is empty")):
        with pytest.raises(SystemExit):
            run_stage("ceiling", lambda: ceiling_from_config(_ci(tmp_path, f"ceiling.tasks={value}")))
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("movgrasp ceiling: error: ") and fragment in err[0], err
