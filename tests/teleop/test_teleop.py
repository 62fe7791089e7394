"""Ideal controller, scripted operator and teaching, with real MuJoCo and real files."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from movgrasp.data.episode import read_episode
from movgrasp.errors import ConfigError
from movgrasp.teleop.ideal import IdealController, run_ideal_episode
from movgrasp.teleop.operator import OperatorConfig, ScriptedOperator
from movgrasp.teleop.record import EVALUATION_SEED_BASE, TeachConfig, demo_plan, run_episode, teach
from movgrasp.world import BeltProfile, ConveyorGraspEnv, WorldConfig

ROOT = Path(__file__).parents[2]


def _operator(name: str) -> OperatorConfig:
    return OperatorConfig.from_dict(yaml.safe_load((ROOT / "conf" / "operator" / f"{name}.yaml").read_text()))


@pytest.fixture(scope="module")
def env():
    e = ConveyorGraspEnv()
    yield e
    e.close()


def test_operator_yaml_mirrors_dataclass():
    assert _operator("careful") == OperatorConfig()
    manual = _operator("manual")
    assert manual.speed_error_gain > 0 and manual.posture_noise_m > OperatorConfig().posture_noise_m
    with pytest.raises(ConfigError, match="reaction_delay_s"):
        OperatorConfig.from_dict({"reaction_delay_s": -1.0})
    with pytest.raises(ConfigError, match="unknown key"):
        OperatorConfig.from_dict({"patience": 3})


def test_grasped_object_is_lifted_and_held(env):
    obs, info = env.reset(seed=EVALUATION_SEED_BASE, options={"lane": "C", "profile": "fixed-75"})
    ctl = IdealController.for_env(env)
    held = []
    for _ in range(140):
        obs, _, _, truncated, info = env.step(ctl.act(obs, info))
        held.append(info["object_between_fingers"] and info["object_height"] > 0.03)
    assert info["is_success"] and truncated
    first = held.index(True)
    assert all(held[first:])  # never slips out once lifted
    assert 0.02 < info["gripper_opening"] < 0.04  # pads rest on the 32 mm cylinder


def test_manual_errors_grow_with_speed():
    op = ScriptedOperator(_operator("manual"))
    op.reset(0, 50.0)
    slow = op.error_scale
    op.reset(0, 100.0)
    assert op.error_scale == pytest.approx(2 * slow)
    careful = ScriptedOperator(_operator("careful"))
    careful.reset(0, 100.0)
    assert careful.error_scale == 1.0


def test_closing_follows_what_is_seen_not_time(env):
    """The operator closes when the object looks centred: under a later release it closes later."""
    op = ScriptedOperator.for_env(env, _operator("careful"))
    closed = []
    for delay in (0, 10):
        run_episode(env, op, lane="C", profile=BeltProfile.fixed(50), object_name="red_cylinder", delay_steps=delay, seed=3)
        closed.append(op.closed_at)
    assert closed[1] - closed[0] == pytest.approx(1.0, abs=0.25)


@pytest.mark.slow
def test_careful_operator_succeeds_at_50rpm(env):
    op = ScriptedOperator.for_env(env, _operator("careful"))
    ok = 0
    tries = 0
    for lane in ("A", "C", "E"):
        for k in range(7):
            _, outcome = run_episode(env, op, lane=lane, profile=BeltProfile.fixed(50), object_name="red_cylinder",
                                     delay_steps=0, seed=k)
            ok += outcome["success"]
            tries += 1
    assert ok / tries >= 0.95


@pytest.mark.slow
@pytest.mark.parametrize(
    "condition, lane",
    [("fixed-100", "E"), ("fixed-88", "D"), ("step-50-100", "B"), ("step-100-50", "A"), ("random", "C")],
)
def test_ideal_controller_ceiling_sample(env, condition, lane):
    wins = sum(run_ideal_episode(env, lane, condition, EVALUATION_SEED_BASE + k) for k in range(4))
    assert wins == 4


def _small_teach(tmp_path: Path, name: str) -> TeachConfig:
    return TeachConfig(slow_dir=f"{name}/slow", manual_dir=f"{name}/manual", slow_lanes=["C"], manual_lanes=["A"],
                       manual_rpms=[75.0], manual_delays=[10], seed=0)


def test_teach_is_deterministic_and_round_trips(tmp_path):
    ops = {"careful": _operator("careful"), "manual": _operator("manual")}
    a = teach(_small_teach(tmp_path, "a"), WorldConfig(), ops, root=tmp_path)
    b = teach(_small_teach(tmp_path, "b"), WorldConfig(), ops, root=tmp_path)
    for set_name in ("slow", "manual"):
        assert len(a[set_name]) == 1
        assert a[set_name][0].read_bytes() == b[set_name][0].read_bytes()
    ep = read_episode(a["manual"][0])
    assert ep.images.shape == (140, 64, 128, 3) and ep.commands.shape == (140, 5)
    assert ep.meta["belt_rpm"] == 75.0 and ep.meta["delay_steps"] == 10 and "retries" in ep.meta
    assert ep.meta["seed"] < EVALUATION_SEED_BASE
    assert np.allclose(np.diff(ep.timestamps), 0.1)
    # the object moves left to right in the image and the command closes the gripper once
    assert ep.commands[0, 4] > 0 and ep.commands[-1, 4] < 0


def test_teach_failing_in_the_second_set_leaves_both_sets_as_they_were(tmp_path, monkeypatch):
    # Issue 16 item 4: both sets are staged and swapped in together, never a new slow/ beside an old manual/.
    import movgrasp.teleop.record as record

    cfg = _small_teach(tmp_path, "raw")
    for set_name in ("slow", "manual"):
        (tmp_path / "raw" / set_name).mkdir(parents=True)
        (tmp_path / "raw" / set_name / "old.npz").write_bytes(b"earlier " + set_name.encode())
    real = record.teach_demo

    def failing(env, operator, spec, *args):
        if spec.set_name == "manual":
            raise RuntimeError("operator gave up")
        return real(env, operator, spec, *args)

    monkeypatch.setattr(record, "teach_demo", failing)
    ops = {"careful": _operator("careful"), "manual": _operator("manual")}
    with pytest.raises(RuntimeError, match="gave up"):
        teach(cfg, WorldConfig(), ops, root=tmp_path)
    for set_name in ("slow", "manual"):
        assert [p.name for p in (tmp_path / "raw" / set_name).iterdir()] == ["old.npz"]
        assert (tmp_path / "raw" / set_name / "old.npz").read_bytes() == b"earlier " + set_name.encode()
    assert sorted(p.name for p in (tmp_path / "raw").iterdir()) == ["manual", "slow"]  # no temporaries left


def test_demo_plan_matches_paper():
    plan = demo_plan(TeachConfig())
    assert [(d.lane, d.rpm) for d in plan["slow"]] == [("A", 50.0), ("C", 50.0), ("E", 50.0)]
    assert len(plan["manual"]) == 27
    assert {(d.rpm, d.delay_steps) for d in plan["manual"]} == {(r, d) for r in (50.0, 75.0, 100.0) for d in (0, 10, 20)}
    assert len(demo_plan(TeachConfig(manual_limit=3))["manual"]) == 3


@pytest.mark.parametrize(
    "values, key",
    [({"slow_lanes": ["A", "X"]}, "slow_lanes"), ({"manual_rpms": [0.0]}, "rpms"), ({"object": "cube"}, "object"),
     ({"manual_delays": [-10]}, "manual_delays"), ({"seed": 200000}, "seed")],
)
def test_bad_teach_config_names_the_key(tmp_path, values, key):
    with pytest.raises(ConfigError, match=key):
        teach(TeachConfig(**{"slow_dir": "s", "manual_dir": "m", **values}), WorldConfig(),
              {"careful": OperatorConfig(), "manual": OperatorConfig(name="manual")}, root=tmp_path)
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.slow
def test_teach_stage_bad_config_exits_with_one_line(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "movgrasp.teach", "hydra.run.dir=" + str(tmp_path), "hydra.output_subdir=null",
         "hydra/job_logging=disabled", "hydra/hydra_logging=disabled", f"paths.raw={tmp_path}/raw",
         "world.roller_radius_m=0"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 2
    assert "movgrasp teach: error:" in result.stderr and "roller_radius_m" in result.stderr
    assert not (tmp_path / "raw").exists()
