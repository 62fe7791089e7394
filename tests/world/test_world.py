"""The twin with real MuJoCo: scene, belt, profiles, objects, events, env API, bad config."""

from __future__ import annotations

import math
import subprocess
import sys
from importlib import resources

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from movgrasp.errors import ConfigError
from movgrasp.vocabulary import CONDITIONS
from movgrasp.world import ENV_ID, OBJECTS, BeltProfile, ConveyorGraspEnv, WorldConfig, register_env
from movgrasp.robot.kinematics import forward, inverse_down

INFO_KEYS = {
    "is_success", "time", "belt_rpm", "object_pos", "object_vel", "ee_pos", "gripper_opening",
    "object_between_fingers", "object_height", "object_tipped", "object_on_belt", "lane_y",
}
HOME_ACTION = np.array([0.0, -1.05, 0.35, 0.70, 0.017], np.float32)


@pytest.fixture(scope="module")
def env():
    e = ConveyorGraspEnv()
    yield e
    e.close()


def _run(env, steps, action=HOME_ACTION):
    infos = []
    for _ in range(steps):
        *_, info = env.step(action)
        infos.append(info)
    return infos


def test_arm_mjcf_is_a_robot_without_world():
    path = resources.files("movgrasp.world") / "assets" / "open_manipulator_x.xml"
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.nu == 5 and model.ngeom > 0
    assert model.key("home").ctrl.tolist() == pytest.approx([0, -1.05, 0.35, 0.70, 0.017])
    assert not any(model.geom(i).name == "belt" for i in range(model.ngeom))
    # servo model: XM430 stall torque 4.1 N m, 18.8 N m/rad
    assert model.actuator_forcerange[0].tolist() == [-4.1, 4.1]
    assert model.actuator_gainprm[0, 0] == pytest.approx(18.8)


def test_gripper_stroke_within_real_20_to_75_mm(env):
    low, high = env.action_space.low[4], env.action_space.high[4]
    assert 0.040 + 2 * low == pytest.approx(0.020, abs=1e-6)
    assert 0.040 + 2 * high == pytest.approx(0.075, abs=1e-6)


def test_kinematics_match_mujoco(env):
    m, d = env.model, mujoco.MjData(env.model)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-1, 1, 4)
        d.qpos[:4] = q
        mujoco.mj_kinematics(m, d)
        assert np.allclose(forward(q), d.site("ee").xpos, atol=1e-9)
    for lane_y in (0.12, 0.22):
        ik = inverse_down(np.array([0.05, lane_y, 0.034]))
        assert ik.reachable and np.allclose(forward(ik.q), [0.05, lane_y, 0.034], atol=1e-9)


def test_random_control_zero_warnings(env):
    env.reset(seed=1, options={"lane": "B"})
    rng = np.random.default_rng(0)
    for _ in range(30):
        env.step(rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32))
    assert int(env.data.warning.number.sum()) == 0


def test_env_checker_and_registration():
    from gymnasium.utils.env_checker import check_env

    # Importing the twin registers nothing (a fresh interpreter: another test may have registered).
    probe = "import gymnasium, movgrasp.world as w; print(w.ENV_ID in gymnasium.registry)"
    assert subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout.strip() == "False"
    env = gym.make(register_env())
    assert register_env() == ENV_ID  # registering again is harmless
    check_env(env.unwrapped, skip_render_check=False)
    obs, info = env.reset(seed=3)
    assert obs["image"].shape == (64, 128, 3) and obs["image"].dtype == np.uint8
    assert obs["joints"].shape == (5,) and obs["joints"].dtype == np.float32
    assert INFO_KEYS <= set(info)
    assert env.render().shape == (64, 128, 3)
    env.close()


@pytest.mark.parametrize("rpm", [50, 100])
def test_belt_carries_object_at_commanded_speed(env, rpm):
    env.reset(seed=0, options={"lane": "C", "profile": {"kind": "fixed", "rpm": rpm}})
    infos = _run(env, 14)
    x0, x1 = infos[3]["object_pos"][0], infos[13]["object_pos"][0]
    speed = (x1 - x0) / 1.0
    expected = rpm * 2 * math.pi / 60 * 0.020
    assert speed == pytest.approx(expected, rel=0.02)
    assert infos[13]["belt_rpm"] == rpm and infos[13]["object_on_belt"]


def test_step_change_takes_effect(env):
    env.reset(seed=0, options={"lane": "C", "profile": BeltProfile.step(50, 100, at_s=0.6)})
    infos = _run(env, 12)
    v_before = infos[4]["object_vel"][0]
    v_after = infos[11]["object_vel"][0]
    assert v_before == pytest.approx(50 * 2 * math.pi / 60 * 0.02, rel=0.02)
    assert v_after == pytest.approx(100 * 2 * math.pi / 60 * 0.02, rel=0.02)
    assert infos[4]["belt_rpm"] == 50 and infos[11]["belt_rpm"] == 100


def test_object_visible_in_camera(env):
    obs, _ = env.reset(seed=0, options={"lane": "C"})
    _run(env, 10)
    image = env.render().astype(int)
    red = (image[..., 0] > 120) & (image[..., 1] < 70) & (image[..., 2] < 70)
    assert red.sum() >= 8  # several pixels
    assert (image.std(axis=(0, 1)) > 5).all()


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_every_object_rides_the_belt(env, name):
    env.reset(seed=0, options={"object": name, "lane": "C"})
    info = _run(env, 12)[-1]
    assert info["object_on_belt"] and not info["object_tipped"]
    assert info["object_vel"][0] > 0.08


def test_push_changes_lane_upright(env):
    env.reset(seed=0, options={"lane": "A", "event": {"kind": "push", "time_s": 0.5, "to_lane": "D"}})
    info = _run(env, 25)[-1]
    assert info["object_pos"][1] == pytest.approx(0.195, abs=0.004)
    assert not info["object_tipped"]


def test_relocate_puts_object_back_upstream(env):
    env.reset(seed=0, options={"lane": "C", "event": {"kind": "relocate", "time_s": 1.5, "x_m": -0.25}})
    infos = _run(env, 40)
    heights = [i["object_pos"][2] for i in infos]
    assert max(heights) > 0.1
    end = infos[-1]
    assert end["object_on_belt"] and not end["object_tipped"]
    later = [i["object_pos"][0] for i in infos[16:]]
    assert min(later) == pytest.approx(-0.25, abs=0.02)  # put back upstream ...
    assert later[-1] > min(later) + 0.05  # ... and riding again


def test_rolled_ball_bounces_off_the_wall(env):
    env.reset(seed=0, options={"lane": "A", "object": "red_ball", "event": {"kind": "roll"}})
    vy = [i["object_vel"][1] for i in _run(env, 20)]
    assert max(vy) > 0.1 and min(vy) < -0.05


@pytest.mark.parametrize("name", ["red_ball", "red_cylinder"])
def test_object_let_go_beside_the_belt_rests_on_the_floor(env, name):
    # Issue 16 item 6: an object dropped beside the belt used to tunnel through the 4 mm
    # floor box at 2-6 m/s and end episodes at z = -73 m. Thrown down hard beside the far wall,
    # it must come to rest on the floor's top face and stay there.
    env.reset(seed=0, options={"lane": "C", "object": name})
    _run(env, 4)  # released onto the belt
    m, d = env.model, env.data
    floor = m.geom("floor").id
    floor_top = m.geom_pos[floor][2] + m.geom_size[floor][2]
    q, v = env._obj_q, env._obj_v
    d.qpos[q : q + 3] = [0.0, 0.40, 0.2]  # beside the belt (far wall at y = 0.267), over the floor
    d.qvel[v : v + 6] = [0.0, 0.0, -6.0, 1.0, 2.0, 3.0]
    infos = _run(env, 15)
    z = [i["object_pos"][2] for i in infos]
    end = infos[-1]
    assert floor_top < min(z[5:]) and max(z[5:]) < floor_top + 0.05  # resting, not falling
    assert abs(end["object_vel"][2]) < 1e-2 and not end["object_on_belt"]
    if name == "red_ball":
        assert z[-1] == pytest.approx(floor_top + env.object_spec.size[0], abs=1e-3)
    assert int(d.warning.number.sum()) == 0


def test_profiles_from_conditions_are_seeded():
    for name in CONDITIONS:
        a, b = BeltProfile.from_condition(name, 7), BeltProfile.from_condition(name, 7)
        assert a == b and all(50 <= r <= 100 for r in a.rpms)
    r1, r2 = BeltProfile.from_condition("random", 1), BeltProfile.from_condition("random", 2)
    assert r1 != r2 and len(r1.rpms) > 3
    step = BeltProfile.from_condition("step-100-50", 3).resolved(0.0, 0.3, 0.02)
    arrival = 0.3 / (100 * 2 * math.pi / 60 * 0.02)
    assert 0.5 <= arrival - step.times_s[1] <= 1.5
    assert step.rpm_at(0.0) == 100 and step.rpm_at(10.0) == 50


def test_success_needs_lift_between_fingers(env):
    env.reset(seed=0, options={"lane": "C"})
    infos = _run(env, 20)
    assert not any(i["is_success"] for i in infos)
    assert all(not i["object_between_fingers"] for i in infos[:5])


@pytest.mark.parametrize(
    "options, key",
    [
        ({"lane": "F"}, "lane"),
        ({"object": "teapot"}, "object"),
        ({"profile": "fixed-170"}, "profile"),  # past world.rpm_limits
        ({"profile": {"kind": "fixed", "rpm": 0}}, "rpm"),
        ({"profile": {"kind": "fixed", "rpm": -50}}, "rpm"),
        ({"profile": {"kind": "warp", "rpm": 50}}, "kind"),
        ({"event": {"kind": "teleport"}}, "event"),
        ({"event": {"kind": "push", "time_s": 1.0, "to_lane": "Z"}}, "to_lane"),
        ({"event": {"kind": "roll"}}, "roll"),
        ({"release_delay_steps": -1}, "release_delay_steps"),
        ({"speed": 3}, "unknown"),
    ],
)
def test_bad_reset_options_name_the_key(env, options, key):
    with pytest.raises(ConfigError, match=key):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize(
    "field, value, key",
    [
        ("roller_radius_m", 0.0, "roller_radius_m"),
        ("roller_radius_m", -0.02, "roller_radius_m"),
        ("episode_steps", 0, "episode_steps"),
        ("control_dt_s", 0.0, "control_dt_s"),
        ("success_height_m", -0.03, "success_height_m"),
        ("image_width", 256, "image_height/image_width must be 64x128"),
        ("default_lane", "Q", "default_lane"),
    ],
)
def test_bad_world_config_names_the_key(field, value, key):
    with pytest.raises(ConfigError, match=key):
        ConveyorGraspEnv(WorldConfig(**{field: value}))


def test_world_yaml_mirrors_dataclass():
    import yaml
    from pathlib import Path

    values = yaml.safe_load((Path(__file__).parents[2] / "conf" / "world" / "default.yaml").read_text())
    assert WorldConfig.from_dict(values) == WorldConfig()
    with pytest.raises(ConfigError, match="unknown key"):
        WorldConfig.from_dict({**values, "belt_colour": "red"})
