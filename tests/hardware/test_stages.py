"""The `teach` (teach.source=hardware) and `evaluate` (robot=hardware) stages on emulated arms.

Each stage body runs on the composition of conf/ with ``robot=hardware``, its serial ports
pointed at emulated XM430 buses and its camera at a video file.
"""

from __future__ import annotations

import json
import os
import signal
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml
from omegaconf import OmegaConf

from conftest import FOLLOWER_IDS, LEADER_IDS, SETTLE_TIMEOUT_S, ScriptedKeys, torque_is_off, wait_until
from movgrasp.compose import compose_params
from movgrasp.data.episode import read_episode
from movgrasp.errors import ConfigError, MovgraspError
from movgrasp.robot.hardware_env import CallbackOperator
from movgrasp.stage import run_stage
from movgrasp.teach import teach_from_config

ROOT = Path(__file__).resolve().parents[2]


def composed(tmp_path, *overrides, emulators=None, calibration_files=None, video=None) -> OmegaConf:
    """conf/ composed with ``overrides``; with ``emulators``, the robot's devices are the emulated ones."""
    cfg = yaml.safe_load(compose_params(ROOT / "conf", [
        f"paths.raw={tmp_path / 'raw'}", f"paths.models={tmp_path / 'models'}",
        f"paths.results={tmp_path / 'results'}", f"paths.reports={tmp_path / 'reports'}", *overrides,
    ]))
    if emulators is not None:
        follower_emu, leader_emu = emulators
        robot = cfg["robot"]
        robot["period_s"] = 0.02
        robot["follower"].update(port=follower_emu.path, calibration=str(calibration_files[0]),
                                 profile_acceleration_ms=0)
        robot["leader"].update(port=leader_emu.path, calibration=str(calibration_files[1]))
        robot["camera"].update(source=str(video), loop_file=True)
        # The stages run on the real clock. The watchdog's holds change nothing these tests check;
        # the time to reach home or the leader's pose bounds only a failing test, so it is generous.
        robot["env"].update(watchdog_s=0.5, home_timeout_s=SETTLE_TIMEOUT_S)
        robot["record"].update(episode_steps=6, watchdog_s=0.5, sync_timeout_s=SETTLE_TIMEOUT_S)
    return OmegaConf.create(cfg)


# ----------------------------------------------------------------------------- teach
def test_teach_records_both_sets_on_hardware(emulated_bus, calibration_files, video_file, tmp_path):
    follower_emu, leader_emu = emulated_bus(FOLLOWER_IDS), emulated_bus(LEADER_IDS)
    cfg = composed(tmp_path, "robot=hardware", "teach.source=hardware", "teach.manual_limit=2",
                   emulators=(follower_emu, leader_emu), calibration_files=calibration_files, video=video_file)
    keys = ScriptedKeys([""] * 5)                       # Enter before each of 3 slow + 2 manual episodes
    written = teach_from_config(cfg, keys=keys)
    raw = tmp_path / "raw"
    assert sorted(p.name for p in (raw / "slow").iterdir()) == [
        "slow_00_A_fixed-50.npz", "slow_01_C_fixed-50.npz", "slow_02_E_fixed-50.npz"]
    assert sorted(p.name for p in (raw / "manual").iterdir()) == ["manual_00_A_fixed-50.npz", "manual_01_C_fixed-50.npz"]
    assert [p.name for p in written["slow"]] == sorted(p.name for p in (raw / "slow").iterdir())
    for set_name in ("slow", "manual"):
        for path in (raw / set_name).iterdir():
            episode = read_episode(path)                # the raw-log reader's own checks
            assert episode.meta["source"] == "hardware" and episode.meta["set"] == set_name
            assert episode.meta["condition"] == "fixed-50" and episode.meta["object"] == "red_cylinder"
            assert episode.length == 6 and episode.images.shape == (6, 64, 128, 3)
    assert "belt fixed-50" in keys.prompts[0] and not keys.answers
    assert not (tmp_path / "reports").exists()          # the twin's contact sheet is for sim demonstrations
    assert wait_until(lambda: torque_is_off(follower_emu))


def test_teach_quit_early_leaves_the_folder_as_it_was(emulated_bus, calibration_files, video_file, tmp_path):
    follower_emu, leader_emu = emulated_bus(FOLLOWER_IDS), emulated_bus(LEADER_IDS)
    cfg = composed(tmp_path, "robot=hardware", "teach.source=hardware",
                   emulators=(follower_emu, leader_emu), calibration_files=calibration_files, video=video_file)
    old = tmp_path / "raw" / "slow" / "slow_00_A_050rpm_d00.npz"
    old.parent.mkdir(parents=True)
    old.write_bytes(b"earlier logs")
    with pytest.raises(MovgraspError, match=r"teach: 1 of 3 slow demonstrations were recorded; .*slow is left as it was"):
        teach_from_config(cfg, keys=ScriptedKeys(["", "q"]))
    assert [p.name for p in old.parent.iterdir()] == [old.name]
    assert wait_until(lambda: torque_is_off(follower_emu))


@pytest.mark.parametrize("overrides, fragment", [
    (["teach.source=lab"], "teach.source: 'lab' (allowed: sim, hardware)"),
    (["teach.source=hardware"], "teach.source: 'hardware' records on the real arm, but robot.backend is 'sim'"),
], ids=["unknown-source", "hardware-without-robot"])
def test_bad_teach_source_is_a_one_line_error(tmp_path, capsys, overrides, fragment):
    cfg = composed(tmp_path, *overrides)
    with pytest.raises(SystemExit) as exc:
        run_stage("teach", lambda: teach_from_config(cfg))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("movgrasp teach: error: ") and fragment in err[0]
    assert not (tmp_path / "raw").exists()


# ----------------------------------------------------------------------------- evaluate
def untrained_checkpoint(path: Path, home) -> None:
    """An untrained lstm policy whose commands stay near the home pose."""
    from movgrasp.models import EncoderConfig, JointNormalizer, ModelConfig, build_model, save_checkpoint
    from movgrasp.models.checkpoint import checkpoint_meta

    model_cfg = ModelConfig(kind="lstm", hidden_dim=4,
                            encoder=EncoderConfig(kind="keypoint", channels=[4], strides=[2], num_keypoints=2, feature_dim=4))
    home = np.asarray(home, np.float32)
    meta = checkpoint_meta(name="lstm", method="proposed", seed=0, model_config=model_cfg, train_config={},
                           joint_input="measured", normalizer=JointNormalizer(home - 0.05, home + 0.05))
    path.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(path, build_model(model_cfg), meta)


def eval_config(tmp_path, emulated_bus, calibration_files, video_file, steps):
    follower_emu = emulated_bus(FOLLOWER_IDS)
    cfg = composed(
        tmp_path, "robot=hardware", "method=proposed", "model=lstm", "seed=0", "eval.workers=2",
        "eval.run_tasks=[table1]", "eval.tasks.table1.conditions=[fixed-50]", "eval.tasks.table1.lanes=[B,C]",
        "eval.tasks.table1.trials=1", f"eval.tasks.table1.episode_steps={steps}",
        emulators=(follower_emu, emulated_bus(LEADER_IDS)), calibration_files=calibration_files, video=video_file,
    )
    untrained_checkpoint(tmp_path / "models" / "proposed-lstm-s0" / "best.ckpt", cfg.robot.env.home)
    return cfg, follower_emu


def test_evaluate_on_hardware_writes_the_operators_verdicts(emulated_bus, calibration_files, video_file, tmp_path):
    import pandas as pd

    from movgrasp.evaluate import evaluate_from_config

    cfg, follower_emu = eval_config(tmp_path, emulated_bus, calibration_files, video_file, steps=5)
    prepared = []
    operator = CallbackOperator(judge=lambda trial: (True, "") if trial["lane"] == "C" else (False, "late"),
                                prepare=prepared.append)
    metrics = evaluate_from_config(cfg, operator=operator)
    out = tmp_path / "results" / "proposed-lstm-s0"
    rows = pd.read_csv(out / "trials.csv", keep_default_na=False)
    assert list(rows["backend"]) == ["hardware", "hardware"] and list(rows["lane"]) == ["B", "C"]
    assert list(rows["success"]) == [0, 1] and list(rows["failure"]) == ["late", ""]
    assert list(rows["episode_time"]) == [pytest.approx(0.1), pytest.approx(0.1)]   # 5 steps of 0.02 s
    assert [(t["task"], t["trial"], t["lane"], t["profile"]) for t in prepared] == [
        ("table1", 0, "B", "fixed-50"), ("table1", 0, "C", "fixed-50")]
    assert metrics["backend"] == "hardware" and metrics["failures"]["counts"]["late"] == 1
    assert json.loads((out / "metrics.json").read_text())["overall"] == {"trials": 2, "successes": 1, "rate": 0.5}
    assert not (out / ".partial").exists()
    assert wait_until(lambda: torque_is_off(follower_emu))


def test_sigterm_during_hardware_evaluation_turns_torque_off(emulated_bus, calibration_files, video_file, tmp_path):
    from movgrasp.evaluate import evaluate_from_config

    cfg, follower_emu = eval_config(tmp_path, emulated_bus, calibration_files, video_file, steps=1000)

    def signal_soon(trial):                     # armed from inside the run, once the handler is in place
        threading.Timer(0.2, lambda: os.kill(os.getpid(), signal.SIGTERM)).start()

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(SystemExit) as exc:
        evaluate_from_config(cfg, operator=CallbackOperator(judge=lambda trial: True, prepare=signal_soon))
    assert exc.value.code == 128 + signal.SIGTERM and signal.getsignal(signal.SIGTERM) == before
    assert wait_until(lambda: torque_is_off(follower_emu))
    assert not (tmp_path / "results" / "proposed-lstm-s0" / "trials.csv").exists()


def test_unknown_backend_is_refused(tmp_path):
    from movgrasp.evaluate import evaluate_from_config

    cfg = composed(tmp_path, "robot.backend=ros")
    with pytest.raises(ConfigError, match=r"robot.backend: 'ros' \(allowed: sim, hardware\)"):
        evaluate_from_config(cfg)
