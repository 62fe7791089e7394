"""studies/closing_geometry.py: the object's offset from the fingertips at the judged closing."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from movgrasp.rollout.labels import LabelConfig
from movgrasp.rollout.loop import TrialLog
from movgrasp.rollout.summaries import ArmFacts

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("closing_geometry_study", ROOT / "studies" / "closing_geometry.py")
study = importlib.util.module_from_spec(spec)
spec.loader.exec_module(study)

ARM = ArmFacts(gripper_open=0.017, gripper_closed=-0.01, belt_direction=(1.0, 0.0, 0.0))
SPEED_PER_RPM = 2.0 * math.pi / 60.0 * 0.02   # the world's belt_speed(1): 20 mm roller


def _log(rpm: list[float], close_at: int | None, offset: tuple[float, float, float], tipped_at: int | None = None) -> TrialLog:
    """A trial of len(rpm) steps: the hand at the origin, the object at ``offset`` at every step."""
    n = len(rpm)
    gripper = np.full(n, ARM.gripper_open)
    if close_at is not None:
        gripper[close_at:] = ARM.gripper_closed
    commands = np.zeros((n, 5), np.float32)
    commands[:, 4] = gripper
    joints = np.zeros((n, 5), np.float32)
    joints[3:, 0] = 0.5   # left home at step 3
    tipped = np.zeros(n, bool)
    if tipped_at is not None:
        tipped[tipped_at:] = True
    info = {
        "time": 0.1 * (np.arange(n) + 1), "belt_rpm": np.asarray(rpm, np.float64),
        "object_pos": np.tile(np.asarray(offset), (n, 1)), "ee_pos": np.zeros((n, 3)),
        "gripper_opening": np.full(n, 0.05), "object_between_fingers": np.zeros(n, bool),
        "object_height": np.zeros(n), "object_tipped": tipped, "object_on_belt": np.ones(n, bool),
        "is_success": np.zeros(n, bool),
    }
    return TrialLog(joints=joints, raw_commands=commands, commands=commands, info=info)


def test_offsets_at_the_closing_are_in_the_belt_frame_in_millimetres():
    row = study.closing_geometry(_log([50.0] * 10, 6, (0.03, -0.01, 0.004)), ARM, LabelConfig(), SPEED_PER_RPM)
    assert row["failure"] == "late" and row["success"] == 0
    assert row["close_step"] == 6 and row["close_time_s"] == pytest.approx(0.7)
    assert row["along_mm"] == pytest.approx(30.0)
    # across = (z x travel) . offset: travel +x, so +y (left of travel) is positive
    assert row["across_mm"] == pytest.approx(-10.0)
    assert row["vertical_mm"] == pytest.approx(4.0)
    assert row["gap_mm"] == pytest.approx(50.0)
    assert row["leave_step"] == 3
    assert row["change_time_s"] is None and row["since_change_s"] is None and row["ignored_change_mm"] is None


def test_a_speed_change_gives_the_travel_a_policy_that_ignored_it_would_be_off_by():
    rpm = [50.0] * 4 + [100.0] * 6   # the belt doubles after step 3
    row = study.closing_geometry(_log(rpm, 8, (0.0, 0.0, 0.0), tipped_at=9), ARM, LabelConfig(), SPEED_PER_RPM)
    assert row["failure"] == "knocked"
    assert row["change_time_s"] == pytest.approx(0.5)
    assert row["since_change_s"] == pytest.approx(0.4)
    assert row["ignored_change_mm"] == pytest.approx(1000.0 * 50.0 * SPEED_PER_RPM * 0.4)
    assert row["rpm_at_close"] == 100.0


def test_no_closing_leaves_the_offsets_empty():
    row = study.closing_geometry(_log([75.0] * 5, None, (0.2, 0.0, 0.0)), ARM, LabelConfig(), SPEED_PER_RPM)
    assert row["failure"] == "no_reach" and row["close_step"] is None
    assert row["along_mm"] is None and row["since_change_s"] is None


def test_the_summary_and_figure_cover_every_policy_and_condition(tmp_path):
    rows = []
    for policy in ("a", "b"):
        for condition, rpm in (("fixed-50", [50.0] * 10), ("step-50-100", [50.0] * 4 + [100.0] * 6)):
            for trial, close in enumerate((6, 8)):
                geometry = study.closing_geometry(_log(rpm, close, (0.02 * trial, 0.0, 0.0)), ARM, LabelConfig(), SPEED_PER_RPM)
                rows.append({"policy": policy, "condition": condition, "lane": "C", "trial": trial, "trial_seed": trial, **geometry})
    df = pd.DataFrame(rows, columns=list(study.COLUMNS))
    table = study.summary_markdown(df)
    assert table.count("\n") == 2 + 4
    assert "| a | step-50-100 | 0/2 | 2 |" in table
    study.draw(df, tmp_path / "closing.png", 15.0)
    assert (tmp_path / "closing.png").stat().st_size > 10_000


def test_a_bad_policy_argument_is_a_one_line_error(tmp_path):
    with pytest.raises(SystemExit, match="expected NAME=CHECKPOINT"):
        study.main(["--params", str(ROOT / "params.yaml"), "--policy", "nocheckpoint", "--out", str(tmp_path)])
    with pytest.raises(SystemExit, match="is not a file"):
        study.main(["--params", str(ROOT / "params.yaml"), "--policy", f"x={tmp_path}/missing.ckpt", "--out", str(tmp_path)])
    assert not any(tmp_path.iterdir())


class _Replay:
    """A policy that sends the dataset's own command (plus ``offset`` rad on j1) at each step."""

    def __init__(self, commands: np.ndarray, offset: float = 0.0):
        self.commands, self.offset, self.t = commands, offset, 0

    def reset(self, batch_size: int = 1) -> None:
        self.t = 0

    def step(self, image, joints):
        out = self.commands[self.t].astype(np.float64).copy()
        out[0] += self.offset
        self.t += 1
        return out


def _dataset(steps: int = 12, close_at: int = 7):
    from movgrasp.data.dataset import SequenceDataset

    commands = np.zeros((1, steps, 5), np.float32)
    commands[0, :, 1] = np.linspace(0.0, 0.6, steps)
    commands[0, :, 4] = 0.017
    commands[0, close_at:, 4] = -0.01
    return SequenceDataset(
        frames=np.zeros((steps, 64, 128, 3), np.uint8), frame_index=np.arange(steps)[None], joints=commands.copy(),
        commands=commands, mask=np.ones((1, steps), bool), source=np.zeros(1, np.int64),
        speed_ratio=np.ones(1), delay_steps=np.zeros(1, np.int64), meta={"sources": [{"meta": {"lane": "C"}}]},
    )


def test_the_offline_fit_is_zero_for_the_sequence_itself_and_grows_with_an_offset():
    from movgrasp.robot.kinematics import forward

    ds = _dataset()
    assert study.demo_close_step(ds.commands[0]) == 7
    for mode in ("teacher", "free"):
        exact = study.sequence_fit(_Replay(ds.commands[0]), ds, 0, mode)
        assert exact["close_step"] == 7 and exact["mean_mm"] == pytest.approx(0.0, abs=1e-9)
    off = study.sequence_fit(_Replay(ds.commands[0], offset=0.05), ds, 0, "teacher")
    q = ds.commands[0, 7].astype(np.float64)
    turned = q.copy()
    turned[0] += 0.05
    step_mm = 1000.0 * np.linalg.norm(forward(turned) - forward(q))
    assert off["max_near_close_mm"] == pytest.approx(step_mm, rel=0.2) and off["near_close_mm"] > 1.0
    opened = ds.commands[0].copy()
    opened[:, 4] = 0.017
    assert study.demo_close_step(opened) is None


def test_the_study_runs_a_real_checkpoint_and_the_ideal_controller_end_to_end(tiny_checkpoint, tmp_path):
    run = tiny_checkpoint.parent
    dataset = run.parent / "proposed.npz"
    slow = tmp_path / "slow"
    _write_slow_demonstration(slow, dataset)
    out = tmp_path / "closing"
    study.main(["--params", str(ROOT / "params.yaml"), "--policy", f"tiny={tiny_checkpoint}", "--policy", "ideal=ideal",
                "--conditions", "step-50-100", "--lanes", "C", "--trials", "1", "--workers", "0",
                "--dataset", str(dataset), "--fit-epochs", str(run), "--slow", str(slow), "--out", str(out)])
    trials = pd.read_csv(out / "closing.csv")
    assert list(trials.policy) == ["tiny", "ideal"]
    ideal = trials[trials.policy == "ideal"].iloc[0]
    # The ground-truth controller grasps, with the object centred between the fingers at closing.
    assert ideal.success == 1 and abs(ideal.along_mm) < 5.0 and ideal.since_change_s > 0
    fit = pd.read_csv(out / "fit.csv")
    assert set(fit["mode"]) == {"teacher", "free"} and len(fit) == 2 * 3 + 2 * 3  # tiny, and both references
    assert list(fit.policy.unique()) == ["tiny", study.HOLD, study.PREVIOUS_COMMAND]
    summary = (out / "fit_summary.md").read_text().splitlines()
    assert len(summary) == 2 + 4 and summary[4].startswith(f"| {study.HOLD} | teacher |")
    epochs = pd.read_csv(out / "fit_epochs.csv")
    saved = sorted((run / "epochs").glob("epoch-*.ckpt"))
    assert len(epochs) == 2 * 3 * (len(saved) + 1) and set(epochs.epoch) == {-1, *(int(p.stem[6:]) for p in saved)}
    for name in ("closing.png", "fit_epochs.png", "closing.md", "fit.md", "fit_summary.md"):
        assert (out / name).stat().st_size > 0
    keypoints = (out / "keypoints.md").read_text().splitlines()
    assert len(keypoints) == 3 and "| tiny | slow_00_A_050rpm_d00 | 16x32 |" in keypoints[2]
    # The 50 rpm belt moves 10.5 mm per 0.1 s step; the twin's camera sees about 5 mm per pixel.
    assert 3.0 < float(keypoints[2].split("|")[5]) < 7.0


def _write_slow_demonstration(folder: Path, dataset: Path) -> None:
    """The tiny dataset's first sequence (the ideal controller at 50 rpm, lane A) as a raw slow log."""
    from movgrasp.data.dataset import load_dataset
    from movgrasp.data.episode import Episode, write_episode

    ds = load_dataset(dataset)
    steps = int(ds.mask[0].sum())
    folder.mkdir(parents=True)
    write_episode(folder / "slow_00_A_050rpm_d00.npz", Episode(
        images=ds.images(0)[:steps], joints=ds.joints[0, :steps], commands=ds.commands[0, :steps],
        timestamps=np.arange(steps) / 10.0,
        meta={"source": "sim", "lane": "A", "fps": 10, "belt_rpm": 50.0, "delay_steps": 0, "seed": 0}))


def test_a_demonstration_closes_where_the_training_loss_says():
    commands = np.zeros((12, 5))
    commands[:, 4] = 0.02
    commands[6:, 4] = -0.01
    assert study.demo_close_step(commands) == 6
    commands[:, 4] = 0.02
    assert study.demo_close_step(commands) is None  # never closes


def _lagging_dataset(steps: int = 12, close_at: int = 7):
    """:func:`_dataset` with measured joints one step behind the commands (a servo that follows them)."""
    ds = _dataset(steps, close_at)
    ds.joints[0, 1:] = ds.commands[0, :-1]
    return ds


def test_the_references_put_the_offline_fit_on_a_scale():
    ds = _lagging_dataset()
    fit = study.dataset_fit("hold", study.HOLD, ds)
    late = study.dataset_fit("late", study.PREVIOUS_COMMAND, ds)
    assert list(fit["mode"]) == ["teacher"] and list(late["mode"]) == ["teacher"]
    # Holding joints that lag by one step is the command one step late; both close one step late.
    assert fit.mean_mm[0] == pytest.approx(late.mean_mm[0]) and fit.mean_mm[0] > 1.0
    assert fit.close_offset_steps[0] == 1 and late.close_offset_steps[0] == 1
    exact = study.sequence_fit(_Replay(ds.commands[0]), ds, 0, "teacher")
    assert exact["close_offset_steps"] == 0 and exact["mean_mm"] == pytest.approx(0.0, abs=1e-9)
    table = study.fit_summary_markdown(pd.concat([fit, late], ignore_index=True)).splitlines()
    assert table[2] == f"| hold | teacher | {fit.mean_mm[0]:.1f} | {fit.near_close_mm[0]:.1f} | +1: 1 | – |"


def test_a_hysteresis_policy_is_read_once_with_its_gripper_as_predicted(tiny_checkpoint):
    """Fed the measured joints, the joints do not depend on the gripper's mode; its switch is the prediction's."""
    import dataclasses

    from movgrasp.data.dataset import load_dataset
    from movgrasp.models import Policy

    ds = load_dataset(tiny_checkpoint.parent.parent / "proposed.npz")
    ck = Policy.from_checkpoint(tiny_checkpoint).checkpoint
    opened, closed = float(ck.normalizer.upper[-1]), float(ck.normalizer.lower[-1])
    predicted = study.sequence_fit(Policy(ck), ds, 0, "teacher").pop("outputs")  # the tiny policy sends it as predicted
    closing = (opened - predicted[:, -1]) / (opened - closed)
    above = float(closing.min() + 0.5 * (closing.max() - closing.min()))  # a threshold the prediction crosses
    gripper = dataclasses.replace(ck.model_config.gripper, mode="hysteresis", close_above=above, open_below=0.0)
    switched = Policy(dataclasses.replace(ck, model_config=dataclasses.replace(ck.model_config, gripper=gripper)))
    raw = study._continuous_gripper(switched)
    assert raw.checkpoint.model_config.gripper.mode == "continuous"
    np.testing.assert_array_equal(study.sequence_fit(raw, ds, 0, "teacher").pop("outputs"), predicted)
    sent = study.sequence_fit(switched, ds, 0, "teacher").pop("outputs")
    np.testing.assert_array_equal(sent[:, :-1], predicted[:, :-1])
    first = study._first_past(closing, above)
    assert first is not None and np.flatnonzero(np.isclose(sent[:, -1], closed))[0] == first
    assert study._first_past(np.array([0.0, 0.4, 0.5, 0.9]), 0.5) == 3
    assert study._first_past(np.zeros(4), 0.5) is None


class _ConstantPolicy:
    """Sends the same arm command and an open gripper at every step."""

    def reset(self, batch_size: int = 1) -> None:
        self.batch = batch_size

    def step(self, image, joints):
        out = np.zeros((self.batch, 5), np.float32)
        out[:, 4] = 0.017
        return out


def _info(along_m: float, between: bool) -> dict:
    return {"object_pos": np.array([along_m, 0.17, 0.02]), "ee_pos": np.array([0.0, 0.17, 0.02]),
            "object_between_fingers": between}


def test_the_gripper_oracle_closes_once_centred_between_the_fingers_and_stays_closed():
    oracle = study.GripperOracle(_ConstantPolicy())
    oracle.reset(2)
    images, joints = np.zeros((2, 64, 128, 3), np.uint8), np.zeros((2, 5), np.float32)
    # row 0 approaches the fingers' centre 8 mm per step; row 1 stays 30 mm off, between the fingers
    sent = []
    for along in (-0.040, -0.032, -0.024, -0.016, -0.008, 0.0, 0.008, 0.040):
        oracle.observe_info([_info(along, between=abs(along) < 0.035), _info(0.030, between=True)])
        sent.append(oracle.step(images, joints)[:, 4].copy())
    sent = np.array(sent)
    # row 0: at -16 mm the next step is predicted at -8 mm, within ORACLE_ALONG_M: closes there, and stays closed
    assert study.ORACLE_ALONG_M == pytest.approx(0.010)
    np.testing.assert_allclose(sent[:3, 0], 0.017, atol=1e-7)
    np.testing.assert_allclose(sent[3:, 0], -0.010, atol=1e-7)
    np.testing.assert_allclose(sent[:, 1], 0.017, atol=1e-7)  # never centred: held open
    assert isinstance(study.make_policy("ideal"), study.IdealPolicy)


def test_a_grasp_held_low_with_the_arm_standing_still_counts_as_stalled():
    log = _log([50.0] * 60, 6, (0.0, 0.0, 0.0))
    log.info["object_between_fingers"][:] = True
    log.info["object_height"][:] = 0.012
    log.commands[:20, 1] = np.linspace(0.0, 0.5, 20)   # the arm moves for 20 steps, then stands still
    log.commands[20:, 1] = 0.5
    row = study.closing_geometry(log, ARM, LabelConfig(), SPEED_PER_RPM)
    assert row["end_height_mm"] == pytest.approx(12.0) and row["end_between"] is True
    assert row["still_steps"] == 40
    df = pd.DataFrame([{"policy": "a", "condition": "fixed-50", **row}], columns=list(study.COLUMNS))
    assert study.stalled(df).tolist() == [True]
    log.commands[50:, 1] = np.linspace(0.5, 1.0, 10)   # moving again near the end: not stalled
    row = study.closing_geometry(log, ARM, LabelConfig(), SPEED_PER_RPM)
    assert row["still_steps"] < study.STALL_STEPS
    assert not study.stalled(pd.DataFrame([row])).any()
    assert "| stalled |" in study.summary_markdown(df)
