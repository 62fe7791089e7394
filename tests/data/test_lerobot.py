"""LeRobot datasets in and out (movgrasp.data.lerobot), with LeRobot's own dataset code.

Every LeRobot dataset here is written locally by LeRobot's writer (``LeRobotDataset.create``,
``add_frame``, ``save_episode``, ``finalize``); nothing touches the hub (HF_HUB_OFFLINE=1,
and the Hugging Face caches live in a temporary folder).
"""

from __future__ import annotations

import os
import tempfile

# Before `datasets` / `huggingface_hub` are imported (they read these once).
os.environ["HF_HUB_OFFLINE"] = "1"
os.environ["HF_DATASETS_OFFLINE"] = "1"
os.environ.setdefault("HF_HOME", tempfile.mkdtemp(prefix="movgrasp-hf-"))

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from movgrasp.data import lerobot
from movgrasp.data.augmentation import AugmentConfig, DatasetSpec
from movgrasp.data.building import build_datasets, write_datasets
from movgrasp.data.dataset import load_dataset
from movgrasp.data.episode import Episode, list_episodes, read_episode, write_episode
from movgrasp.data.lerobot.api import _quiet
from movgrasp.data.lerobot.importer import _to_uint8_hwc
from movgrasp.extras import MissingExtraError

pytest.importorskip("ledataset.datasets", reason="the 'lerobot' extra is not installed (make setup installs it)")

#: Frames stored as h264 video come back within these bounds (uint8 units), on frames
#: like the twin's (smooth background, a small red object): chroma subsampling blurs
#: the object's edges, the rest is within a few units. Docs state the same numbers.
VIDEO_MEAN_ABS_MAX = 3.0
VIDEO_P99_ABS_MAX = 12.0


def synthetic_log(index: int, steps: int = 24, shape=(64, 128, 3)) -> Episode:
    """A twin-like log: a gradient background, a red square moving along the belt, seeded joints."""
    h, w, _ = shape
    yy, xx = np.mgrid[0:h, 0:w]
    base = np.stack([40 + xx * 60 // w, 60 + yy * 60 // h, np.full_like(xx, 90)], -1).astype(np.uint8)
    images = np.repeat(base[None], steps, 0)
    for t in range(steps):
        x = min(4 + 4 * t, w - 9)
        images[t, 20 + 6 * index : 28 + 6 * index, x : x + 8] = (220, 30, 30)
    rng = np.random.default_rng(index)
    joints = rng.standard_normal((steps, 5)).astype(np.float32)
    commands = rng.standard_normal((steps, 5)).astype(np.float32)
    timestamps = np.arange(steps, dtype=np.float64) * 0.1 + rng.uniform(0, 1e-3, steps).cumsum()  # hardware-like jitter
    meta = {"source": "hardware", "lane": "ACE"[index % 3], "belt_rpm": 50.0, "fps": 10.0, "seed": index,
            "belt_profile": {"kind": "fixed", "rpms": [50.0]}, "operator": {"name": "leader"}}
    return Episode(images, joints, commands, timestamps, meta)


@pytest.fixture
def raw_dir(tmp_path: Path) -> Path:
    folder = tmp_path / "raw" / "slow"
    for i in range(3):
        write_episode(folder / f"slow_{i:02d}_{'ACE'[i]}.npz", synthetic_log(i))
    return folder


def write_foreign(root: Path, *, fps: int = 30, frames: int = 45, episodes: int = 2, cameras=("observation.images.top",),
                  state_dim: int = 6, image_hw=(96, 96)) -> dict:
    """A LeRobot dataset as another robot would record it, written by LeRobot's writer; returns its arrays."""
    api = lerobot.lerobot_api()
    names = [f"m{i}" for i in range(state_dim)]
    features = {cam: {"dtype": "image", "shape": (*image_hw, 3), "names": ["height", "width", "channels"]} for cam in cameras}
    features["observation.state"] = {"dtype": "float32", "shape": (state_dim,), "names": names}
    features["action"] = {"dtype": "float32", "shape": (state_dim,), "names": names}
    rng = np.random.default_rng(7)
    out = {"state": [], "action": [], "images": []}
    with _quiet():
        ds = api.LeRobotDataset.create("test/foreign", fps=fps, features=features, root=root, robot_type="so100",
                                       use_videos=False, video_backend="pyav")
        for _ in range(episodes):
            state = rng.standard_normal((frames, state_dim)).astype(np.float32)
            action = rng.standard_normal((frames, state_dim)).astype(np.float32)
            images = rng.integers(0, 256, (frames, *image_hw, 3), dtype=np.uint8)
            for t in range(frames):
                frame = {cam: images[t] for cam in cameras}
                ds.add_frame(frame | {"observation.state": state[t], "action": action[t], "task": "pick the cube"})
            ds.save_episode(parallel_encoding=False)
            out["state"].append(state)
            out["action"].append(action)
            out["images"].append(images)
        ds.finalize()
    return out


def test_raw_round_trip_is_bit_identical(raw_dir: Path, tmp_path: Path):
    """raw -> LeRobot (PNG frames) -> raw: the same files, every key the same bits, meta included."""
    exported = lerobot.export_lerobot(raw_dir, tmp_path / "lerobot")
    assert (exported / "meta" / "info.json").is_file() and (exported / lerobot.SIDECAR).is_file()
    back = lerobot.import_lerobot(exported, tmp_path / "back")
    assert [p.name for p in back] == [p.name for p in list_episodes(raw_dir)]
    for original in list_episodes(raw_dir):
        a, b = read_episode(original), read_episode(tmp_path / "back" / original.name)
        for key in ("images", "joints", "commands", "timestamps"):
            assert np.array_equal(getattr(a, key), getattr(b, key)), key
            assert getattr(a, key).dtype == getattr(b, key).dtype
        assert a.meta == b.meta


def test_exported_dataset_reads_back_with_lerobot(raw_dir: Path, tmp_path: Path):
    """What LeRobot itself sees: features, fps, episodes, frames and vectors of each step."""
    lerobot.export_lerobot(raw_dir, tmp_path / "lerobot")
    ds, _ = lerobot.open_lerobot(tmp_path / "lerobot")
    logs = [read_episode(p) for p in list_episodes(raw_dir)]
    assert ds.meta.fps == 10 and ds.num_episodes == 3 and ds.num_frames == sum(e.length for e in logs)
    assert ds.meta.camera_keys == [lerobot.CAMERA_KEY]
    assert ds.meta.features[lerobot.STATE_KEY]["names"] == list(lerobot.JOINT_NAMES)
    item = ds[logs[0].length + 5]  # episode 1, step 5
    assert item["episode_index"].item() == 1 and item["task"] == lerobot.ExportConfig().task
    assert np.array_equal(item[lerobot.STATE_KEY].numpy(), logs[1].joints[5])
    assert np.array_equal(item[lerobot.ACTION_KEY].numpy(), logs[1].commands[5])
    assert np.array_equal(_to_uint8_hwc(item[lerobot.CAMERA_KEY][None])[0], logs[1].images[5])
    assert item[lerobot.AUGMENTATION_KEY].tolist() == [1.0, 0.0]


def test_video_round_trip_within_tolerance(raw_dir: Path, tmp_path: Path):
    """Frames stored as h264: within the stated bounds and on the right step; the rest bit-identical."""
    lerobot.export_lerobot(raw_dir, tmp_path / "lerobot", lerobot.ExportConfig(video=True))
    assert list((tmp_path / "lerobot" / "videos").rglob("*.mp4"))
    lerobot.import_lerobot(tmp_path / "lerobot", tmp_path / "back")
    from movgrasp.analysis.attention import object_x

    for original in list_episodes(raw_dir):
        a, b = read_episode(original), read_episode(tmp_path / "back" / original.name)
        for key in ("joints", "commands", "timestamps"):
            assert np.array_equal(getattr(a, key), getattr(b, key)), key
        assert a.meta == b.meta
        error = np.abs(a.images.astype(np.int16) - b.images.astype(np.int16))
        assert error.mean() <= VIDEO_MEAN_ABS_MAX and np.percentile(error, 99) <= VIDEO_P99_ABS_MAX
        # Each decoded frame is its own step's (the object is where it was then, within a pixel).
        assert np.nanmax(np.abs(object_x(a.images) - object_x(b.images))) * 127 < 1.0


def test_augmented_dataset_export_carries_speed_ratio_and_delay(raw_dir: Path, tmp_path: Path):
    config = AugmentConfig(
        proposed=DatasetSpec("slow", (1.0, 1.5, 2.0), (0, 3)), conventional=DatasetSpec("slow"),
        test=DatasetSpec("slow", (1.25,), (2,)), length=26, input_dir=str(tmp_path / "raw"), figure=None,
    )
    write_datasets(build_datasets(config), tmp_path / "datasets")
    proposed = load_dataset(tmp_path / "datasets" / "proposed.npz")
    lerobot.export_lerobot(tmp_path / "datasets" / "proposed.npz", tmp_path / "lerobot")
    ds, _ = lerobot.open_lerobot(tmp_path / "lerobot")
    assert ds.num_episodes == len(proposed) == 18
    side = json.loads((tmp_path / "lerobot" / lerobot.SIDECAR).read_text())
    assert side["kind"] == "dataset" and side["dataset"]["name"] == "proposed"
    for i in range(len(proposed)):
        info = ds.meta.episodes[i]
        real = proposed.mask[i]
        assert info["length"] == int(real.sum())  # the real steps, without the end padding
        first = ds[int(info["dataset_from_index"])]
        assert first[lerobot.AUGMENTATION_KEY].tolist() == [float(proposed.speed_ratio[i]), float(proposed.delay_steps[i])]
        last = ds[int(info["dataset_to_index"]) - 1]
        assert np.array_equal(last[lerobot.STATE_KEY].numpy(), proposed.joints[i][real][-1])
        entry = side["episodes"][i]
        assert (entry["speed_ratio"], entry["delay_steps"]) == (float(proposed.speed_ratio[i]), int(proposed.delay_steps[i]))
        assert entry["source_file"] == proposed.meta["sources"][int(proposed.source[i])]["file"]
    # Imported back, each sequence is a log that names its ratio and delay.
    logs = lerobot.import_lerobot(tmp_path / "lerobot", tmp_path / "back")
    meta = read_episode(logs[4]).meta
    assert (meta["speed_ratio"], meta["delay_steps"]) == (float(proposed.speed_ratio[4]), int(proposed.delay_steps[4]))
    assert np.array_equal(read_episode(logs[4]).commands, proposed.commands[4][proposed.mask[4]])


def test_import_converts_fps_selects_entries_and_resizes(tmp_path: Path):
    """30 Hz, 6-entry vectors, 96x96 frames -> 10 Hz logs of 5 joints at 64x128."""
    data = write_foreign(tmp_path / "foreign", fps=30, frames=45)
    cfg = lerobot.ImportConfig(state_index=("m0", "m1", "m2", "m3", "m5"), action_index=(0, 1, 2, 3, 5))
    files = lerobot.import_lerobot(tmp_path / "foreign", tmp_path / "raw", cfg)
    assert [p.name for p in files] == ["lerobot_0000.npz", "lerobot_0001.npz"]
    log = read_episode(files[1])
    picked = np.arange(0, 45, 3)  # every third frame: t = 0, 0.1, ... 1.4 s
    assert log.length == 15
    assert np.array_equal(log.joints, data["state"][1][picked][:, [0, 1, 2, 3, 5]])
    assert np.array_equal(log.commands, data["action"][1][picked][:, [0, 1, 2, 3, 5]])
    assert np.allclose(log.timestamps, np.arange(15) * 0.1, atol=1e-6)
    assert log.images.shape == (15, 64, 128, 3)
    import cv2

    assert np.array_equal(log.images[2], cv2.resize(data["images"][1][6], (128, 64), interpolation=cv2.INTER_AREA))
    assert log.meta["source"] == "lerobot" and log.meta["fps"] == 10.0
    assert log.meta["lerobot"] | {"dataset": None} == log.meta["lerobot"] | {
        "dataset": None, "episode_index": 1, "fps": 30.0, "steps": 45, "camera_key": "observation.images.top",
        "state_index": [0, 1, 2, 3, 5], "action_index": [0, 1, 2, 3, 5], "tasks": ["pick the cube"],
    }


def test_augmentation_runs_on_an_imported_set(tmp_path: Path):
    write_foreign(tmp_path / "foreign", fps=10, frames=20, episodes=3, state_dim=5, image_hw=(64, 128))
    lerobot.import_lerobot(tmp_path / "foreign", tmp_path / "raw" / "lerobot", lerobot.ImportConfig(steps=18))
    config = AugmentConfig(
        proposed=DatasetSpec("lerobot", (1.0, 1.5, 2.0), (0, 2)), conventional=DatasetSpec("lerobot"),
        test=DatasetSpec("lerobot", (1.25,), (1,)), length=20, input_dir=str(tmp_path / "raw"), figure=None,
    )
    summary = write_datasets(build_datasets(config), tmp_path / "datasets")["datasets"]
    assert (summary["proposed"]["sequences"], summary["conventional"]["sequences"], summary["test"]["sequences"]) == (18, 3, 3)
    proposed = load_dataset(tmp_path / "datasets" / "proposed.npz")
    assert proposed.meta["sources"][0]["meta"]["source"] == "lerobot"


def _cli(argv: list[str], capsys) -> tuple[int, str]:
    code = lerobot.main(argv)
    return code, capsys.readouterr().err


BAD_IMPORTS = {
    "missing camera key": (dict(), ["--camera-key", "observation.images.wrist"], "camera key 'observation.images.wrist'"),
    "several cameras": (dict(cameras=("observation.images.top", "observation.images.side")), [], "--camera-key"),
    "missing state key": (dict(), ["--state-key", "observation.joints"], "key 'observation.joints'"),
    "state of 6 entries": (dict(), [], "key 'observation.state' has 6 entries"),
    "index picks 4": (dict(), ["--state-index", "0,1,2,3", "--action-index", "0,1,2,3,4"], "picks 4 entries"),
    "index out of range": (dict(), ["--state-index", "0,1,2,3,9", "--action-index", "0,1,2,3,4"], "index 9 is out of range"),
    "unknown entry name": (dict(), ["--state-index", "m0,m1,m2,m3,elbow", "--action-index", "0,1,2,3,4"], "no entry named 'elbow'"),
    "action of 6 entries": (dict(), ["--state-index", "0,1,2,3,4"], "key 'action' has 6 entries"),
    "fps below 10 Hz": (dict(fps=5), ["--state-index", "0,1,2,3,4", "--action-index", "0,1,2,3,4"], "'fps' is 5 Hz"),
    "episodes too short": (dict(), ["--state-index", "0,1,2,3,4", "--action-index", "0,1,2,3,4", "--steps", "40"], "fewer than --steps 40"),
    "no such episode": (dict(), ["--state-index", "0,1,2,3,4", "--action-index", "0,1,2,3,4", "--episodes", "0,5"], "episode 5 does not exist"),
}


@pytest.mark.parametrize("case", sorted(BAD_IMPORTS))
def test_bad_import_is_one_line_naming_the_key(case: str, tmp_path: Path, capsys):
    dataset_kwargs, args, expected = BAD_IMPORTS[case]
    write_foreign(tmp_path / "foreign", frames=12, **dataset_kwargs)
    out = tmp_path / "raw"
    code, err = _cli(["import", str(tmp_path / "foreign"), "--out", str(out), *args], capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("movgrasp lerobot: error: ") and expected in err, err
    assert not out.exists() and not list(tmp_path.glob(".raw.*"))  # nothing written, no temporary left


def test_bad_paths_are_one_line(raw_dir: Path, tmp_path: Path, capsys):
    code, err = _cli(["import", str(raw_dir), "--out", str(tmp_path / "x")], capsys)
    assert code == 2 and "not a LeRobot dataset (no meta/info.json)" in err and err.count("\n") == 1
    code, err = _cli(["import", "no such thing", "--out", str(tmp_path / "x")], capsys)
    assert code == 2 and "not a hub repo id" in err
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "file").write_text("keep")
    code, err = _cli(["export", str(raw_dir), "--out", str(tmp_path / "taken")], capsys)
    assert code == 2 and "--force" in err and (tmp_path / "taken" / "file").read_text() == "keep"
    empty = tmp_path / "empty"
    empty.mkdir()
    code, err = _cli(["export", str(empty), "--out", str(tmp_path / "y")], capsys)
    assert code == 2 and "no raw logs" in err and not (tmp_path / "y").exists()


def test_bad_log_in_an_export_names_the_file(raw_dir: Path, tmp_path: Path, capsys):
    bad = synthetic_log(5)
    bad.meta["fps"] = 15.0
    write_episode(raw_dir / "slow_09_bad.npz", bad)
    code, err = _cli(["export", str(raw_dir), "--out", str(tmp_path / "lerobot")], capsys)
    assert code == 2 and "slow_09_bad.npz: meta.fps is 15" in err and not (tmp_path / "lerobot").exists()


def test_cli_round_trip(raw_dir: Path, tmp_path: Path, capsys):
    assert lerobot.main(["export", str(raw_dir), "--out", str(tmp_path / "lerobot")]) == 0
    assert lerobot.main(["import", str(tmp_path / "lerobot"), "--out", str(tmp_path / "back")]) == 0
    assert sorted(p.name for p in (tmp_path / "back").iterdir()) == sorted(p.name for p in raw_dir.iterdir())


def test_missing_extra_names_it(monkeypatch):
    """Without the extra the module still imports; using it names the pip extra."""
    lerobot.lerobot_api.cache_clear()
    monkeypatch.setitem(sys.modules, "ledataset", None)
    monkeypatch.setitem(sys.modules, "ledataset.datasets", None)
    try:
        with pytest.raises(MissingExtraError, match=r"'lerobot' extra .*pip install -e '\.\[lerobot\]'"):
            lerobot.lerobot_api()
    finally:
        lerobot.lerobot_api.cache_clear()


def test_torchvision_stand_in_leaves_nothing_behind():
    """The stand-in torchvision exists only while LeRobot's modules import."""
    lerobot.lerobot_api()
    assert "torchvision" not in sys.modules or hasattr(sys.modules["torchvision"], "__version__")


def test_docs_state_the_video_bounds_this_file_checks():
    text = " ".join((Path(__file__).resolve().parents[2] / "docs" / "datasets.md").read_text(encoding="utf-8").split())
    assert f"mean absolute error of {VIDEO_MEAN_ABS_MAX:g} and a 99th percentile of {VIDEO_P99_ABS_MAX:g}" in text
