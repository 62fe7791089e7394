"""Augmented datasets from real raw-log files: exact frames, arrival shifts, format, the stage.

Synthetic teaching logs are written with :func:`write_episode`; their pixels encode the
source and the step (channel 0 = step % 256, channel 1 = step // 256, channel 2 = source),
so every stored image can be traced back to the one source frame it must equal, bit for
bit. An "object" (a bright column) enters the image at a known step, so its arrival in
each augmented sequence can be measured from the images alone.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from movgrasp.data.augmentation import AugmentConfig, DatasetSpec
from movgrasp.data.building import SourceSet, build_dataset, build_datasets, load_sources, write_datasets
from movgrasp.data.dataset import KEYS, SequenceDataset, load_dataset, save_dataset
from movgrasp.data.episode import Episode, write_episode
from movgrasp.errors import ConfigError, DataFormatError, UpstreamMissingError

H, W = 4, 24
ARRIVAL = 30  # source step at which the object's column enters the image


def object_column(step: int, source: int) -> int:
    """Column of the object at ``step``: off-image (-1) before ARRIVAL, then moving right."""
    return -1 if step < ARRIVAL else min((step - ARRIVAL) // 4 + source, W - 1)


def make_episode(steps: int = 40, source: int = 0, h: int = H, w: int = W) -> Episode:
    t = np.arange(steps)
    images = np.zeros((steps, h, w, 3), dtype=np.uint8)
    images[..., 0] = (t % 256)[:, None, None]
    images[..., 1] = (t // 256)[:, None, None]
    images[..., 2] = source
    for k in range(steps):
        col = object_column(k, source)
        if col >= 0 and col < w:
            images[k, :, col, 2] = 255
    joints = np.stack([t + 1000.0 * source + j / 10 for j in range(5)], axis=1).astype(np.float32)
    commands = (joints + 0.5).astype(np.float32)
    return Episode(
        images=images,
        joints=joints,
        commands=commands,
        timestamps=t / 10.0 + 0.001 * (t % 3),  # jittered: the output grid is rewritten
        meta={"source": "sim", "lane": "ACE"[source % 3], "fps": 10, "seed": source},
    )


def write_set(folder: Path, n_sources: int = 3, steps: int = 40, **kw) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    return [write_episode(folder / f"episode_{s:03d}.npz", make_episode(steps, s, **kw)) for s in range(n_sources)]


def decode(frame: np.ndarray) -> tuple[int, int]:
    """(source, step) a synthetic frame shows."""
    step = int(frame[0, 0, 0]) + 256 * int(frame[0, 0, 1])
    source = int(np.median(frame[..., 2]))
    return source, step


def arrival(images: np.ndarray) -> int:
    """First sequence step at which the object is in the image."""
    seen = (images[..., 2] == 255).any(axis=(1, 2))
    return int(np.argmax(seen)) if seen.any() else -1


@pytest.fixture
def raw(tmp_path):
    write_set(tmp_path / "raw" / "slow", 3, 40)
    write_set(tmp_path / "raw" / "manual", 4, 40)
    return tmp_path / "raw"


def small_config(tmp_path, **kw) -> AugmentConfig:
    base = AugmentConfig(
        proposed=DatasetSpec("slow", (1.0, 1.5, 2.0), (0, 4, 8)),
        conventional=DatasetSpec("manual"),
        test=DatasetSpec("slow", (1.25, 1.75), (2, 6)),
        length=40,
        input_dir=str(tmp_path / "raw"),
        output_dir=str(tmp_path / "out"),
        figure=None,
    )
    return replace(base, **kw)


# --- content ----------------------------------------------------------------------------


def test_every_frame_and_joint_is_the_source_step_at_the_right_index(raw, tmp_path):
    ds = build_datasets(small_config(tmp_path))["proposed"]
    assert len(ds) == 27 and ds.length == 40 and ds.frames.shape == (120, H, W, 3)
    sources = [make_episode(40, s) for s in range(3)]
    for i in range(len(ds)):
        s, r, d = int(ds.source[i]), float(ds.speed_ratio[i]), int(ds.delay_steps[i])
        src = sources[s]
        r_exact = {1.0: 1, 1.5: 1.5, 2.0: 2}[r]
        fast = [math.floor(k * r_exact) for k in range(math.ceil(40 / r_exact))]
        expected = ([0] * d + fast)[:40]
        expected += [expected[-1]] * (40 - len(expected))
        images = ds.images(i)
        for t in range(40):
            assert decode(images[t]) == (s, expected[t])
            assert np.array_equal(images[t], src.images[expected[t]])  # bit-identical
        np.testing.assert_array_equal(ds.joints[i], src.joints[expected])
        np.testing.assert_array_equal(ds.commands[i], src.commands[expected])
        assert int(ds.mask[i].sum()) == min(d + len(fast), 40)


def test_joint_timing_moves_only_the_joints_and_only_where_steps_were_skipped(raw, tmp_path):
    from movgrasp.data.augmentation import joint_steps

    plain = build_datasets(small_config(tmp_path))
    timed = build_datasets(small_config(tmp_path, joint_timing="after_previous_command"))
    for name in ("proposed", "test"):
        a, b = plain[name], timed[name]
        np.testing.assert_array_equal(a.frame_index, b.frame_index)
        np.testing.assert_array_equal(a.commands, b.commands)
        for i in range(len(a)):
            src = make_episode(40, int(a.source[i]))
            kept = np.array([decode(f)[1] for f in a.images(i)])
            np.testing.assert_array_equal(b.joints[i], src.joints[joint_steps(kept, "after_previous_command", a.mask[i])])
            assert np.array_equal(a.joints[i], b.joints[i]) == (float(a.speed_ratio[i]) == 1.0)
        assert b.meta["config"]["joint_timing"] == "after_previous_command" and "joint_timing" not in a.meta["config"]
    np.testing.assert_array_equal(plain["conventional"].joints, timed["conventional"].joints)  # ratio 1: as taught
    with pytest.raises(ConfigError, match="augment.joint_timing"):
        build_datasets(small_config(tmp_path, joint_timing="early"))


def test_speed_change_sequences_play_the_source_at_the_changed_rate(tmp_path):
    from movgrasp.data.augmentation import change_indices, change_step

    folder = tmp_path / "raw" / "slow"
    folder.mkdir(parents=True)
    for s in range(2):
        episode = make_episode(60, s)
        episode.commands[:, 4] = np.where(np.arange(60) < 30 + s, 0.017, -0.010)  # closes at step 30 + s
        write_episode(folder / f"episode_{s:03d}.npz", episode)
    write_set(tmp_path / "raw" / "manual", 1, 60)
    spec = DatasetSpec("slow", (1.0,), (0, 4), speed_changes=((1.0, 2.0), (2.0, 1.0)), change_leads_s=(0.5,))
    ds = build_datasets(small_config(tmp_path, proposed=spec, length=60))["proposed"]
    assert len(ds) == 2 * (2 + 2 * 2)
    changes = ds.meta["speed_changes"]
    assert ds.meta["config"]["speed_changes"] == [[1.0, 2.0], [2.0, 1.0]]
    for i in range(len(ds)):
        s, d = int(ds.source[i]), int(ds.delay_steps[i])
        if changes[i] is None:
            continue
        r1, r2 = float(ds.speed_ratio[i]), changes[i]["to"]
        steps, k = change_indices(60, r1, r2, change_step(30 + s, r1, 0.5, 10.0))
        expected = ([0] * d + steps.tolist())[:60]
        assert [decode(f) for f in ds.images(i)[: len(expected)]] == [(s, t) for t in expected]
        assert changes[i]["at_step"] == k + d
    assert sum(c is not None for c in changes) == 8
    # change_steps: the last step whose frame the unchanged sequence (same source, ratio, delay) shows too
    steps, compared = ds.change_steps, 0
    for i in range(len(ds)):
        if changes[i] is None:
            assert steps[i] == -1
            continue
        plain_i = next((j for j in range(len(ds)) if changes[j] is None and ds.source[j] == ds.source[i]
                        and ds.speed_ratio[j] == ds.speed_ratio[i] and ds.delay_steps[j] == ds.delay_steps[i]), None)
        if plain_i is None:  # 2 -> 1: the grid has no fixed ratio 2
            continue
        compared += 1
        k = int(steps[i])
        np.testing.assert_array_equal(ds.frame_index[i, :k + 1], ds.frame_index[plain_i, :k + 1])
        assert ds.frame_index[i, k + 1] != ds.frame_index[plain_i, k + 1]
    assert compared == 4
    np.testing.assert_array_equal(ds.batch([1, 2]).change_step, steps[[1, 2]])
    plain = build_datasets(small_config(tmp_path, length=60))["proposed"]
    assert "speed_changes" not in plain.meta and "speed_changes" not in plain.meta["config"]  # the paper's bytes


def test_conventional_is_the_logs_unchanged(raw, tmp_path):
    ds = build_datasets(small_config(tmp_path))["conventional"]
    assert len(ds) == 4 and ds.mask.all()
    for s in range(4):
        src = make_episode(40, s)
        np.testing.assert_array_equal(ds.images(s), src.images)
        np.testing.assert_array_equal(ds.joints[s], src.joints)
        np.testing.assert_array_equal(ds.commands[s], src.commands)
    np.testing.assert_array_equal(ds.timestamps, np.arange(40) / 10.0)  # rewritten to the 10 Hz grid


@pytest.mark.parametrize("ratio", [1.0, 1.25, 1.5, 2.0])
@pytest.mark.parametrize("delay", [-10, -3, 0, 5, 9])
def test_delay_and_trim_shift_the_arrival_by_that_many_steps(tmp_path, ratio, delay):
    write_set(tmp_path / "slow", 1, 80)
    ds = build_dataset("x", DatasetSpec("slow", (ratio,), (0, delay) if delay else (0,)), load_sources(tmp_path / "slow"), length=90)
    base = arrival(ds.images(0))
    assert base == math.ceil(ARRIVAL / ratio)  # first k with floor(k * ratio) >= ARRIVAL
    if delay:
        assert arrival(ds.images(1)) == base + delay


def test_mask_marks_only_the_end_padding(raw, tmp_path):
    ds = build_datasets(small_config(tmp_path))["test"]
    for i in range(len(ds)):
        n = int(ds.mask[i].sum())
        assert ds.mask[i, :n].all() and not ds.mask[i, n:].any()
        assert (ds.frame_index[i, n:] == ds.frame_index[i, n - 1]).all()
        assert (ds.joints[i, n:] == ds.joints[i, n - 1]).all()


def test_batch_encodes_each_frame_once(raw, tmp_path):
    ds = build_datasets(small_config(tmp_path))["proposed"]
    batch = ds.batch([0, 1, 2, 5])
    assert len(batch.frames) == len(np.unique(ds.frame_index[[0, 1, 2, 5]]))
    for b, i in enumerate(batch.ids):
        np.testing.assert_array_equal(batch.frames[batch.frame_index[b]], ds.images(i))
    np.testing.assert_array_equal(batch.joints, ds.joints[[0, 1, 2, 5]])
    items = list(ds.iter_sequences())
    assert len(items) == 27
    fi, joints, commands, mask = items[4]
    np.testing.assert_array_equal(ds.frames[fi], ds.images(4))
    assert joints.shape == commands.shape == (40, 5) and mask.shape == (40,)


# --- files ------------------------------------------------------------------------------


def test_round_trip_and_same_bytes(raw, tmp_path):
    cfg = small_config(tmp_path)
    summary = write_datasets(build_datasets(cfg), cfg.output_dir)
    first = {p.name: p.read_bytes() for p in Path(cfg.output_dir).iterdir()}
    write_datasets(build_datasets(cfg), cfg.output_dir)
    assert {p.name: p.read_bytes() for p in Path(cfg.output_dir).iterdir()} == first
    assert sorted(first) == ["conventional.npz", "proposed.npz", "summary.json", "test.npz"]
    assert summary["datasets"]["proposed"]["sequences"] == 27
    assert summary["datasets"]["test"]["sequences"] == 12
    back = load_dataset(Path(cfg.output_dir) / "proposed.npz")
    again = build_datasets(cfg)["proposed"]
    for key in KEYS[:-1]:
        np.testing.assert_array_equal(getattr(back, key), getattr(again, key))
        assert getattr(back, key).dtype == getattr(again, key).dtype
    assert back.meta == json.loads(json.dumps(again.meta))
    assert back.meta["sources"][1]["file"] == "slow/episode_001.npz"
    assert back.meta["sources"][1]["frame_offset"] == 40
    with np.load(Path(cfg.output_dir) / "proposed.npz", allow_pickle=False) as data:
        assert sorted(data.files) == sorted(KEYS)


def _good(tmp_path) -> SequenceDataset:
    write_set(tmp_path / "slow", 2, 20)
    return build_dataset("proposed", DatasetSpec("slow", (1.0, 2.0), (0, 3)), load_sources(tmp_path / "slow"), length=20)


def _corrupt(tmp_path, **changes) -> Path:
    ds = _good(tmp_path)
    arrays = {key: getattr(ds, key) for key in KEYS[:-1]}
    arrays["meta"] = np.array(json.dumps(ds.meta))
    arrays.update(changes)
    path = tmp_path / "bad.npz"
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    return path


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda ds: {"mask": None}, "missing key 'mask'"),
        (lambda ds: {"extra": np.zeros(1)}, r"unexpected entries \['extra.npy'\]"),
        (lambda ds: {"joints": ds.joints.astype(np.float64)}, "key 'joints' has dtype float64"),
        (lambda ds: {"frame_index": ds.frame_index + 100}, "key 'frame_index' points outside"),
        (lambda ds: {"frame_index": np.where(np.arange(20) < 5, ds.frame_index, ds.frame_index + 20).astype(np.int32)}, "key 'frame_index' points outside"),
        (lambda ds: {"mask": ~ds.mask}, "key 'mask' must be True on the first real steps"),
        (lambda ds: {"commands": np.full_like(ds.commands, np.nan)}, "key 'commands' holds NaN"),
        (lambda ds: {"speed_ratio": np.full_like(ds.speed_ratio, 0.5)}, "key 'speed_ratio' holds values < 1"),
        (lambda ds: {"source": ds.source + 5}, "key 'source' holds indices outside"),
        (lambda ds: {"meta": np.array("{not json")}, "key 'meta' is not valid JSON"),
        (lambda ds: {"meta": np.array(json.dumps({**ds.meta, "length": 7}))}, "meta.length is 7"),
        (lambda ds: {"meta": np.array(json.dumps({k: v for k, v in ds.meta.items() if k != "fps"}))}, "lacks 'fps'"),
        (lambda ds: {"joints": ds.joints[:, :-1]}, r"key 'joints' has shape \(8, 19, 5\)"),
        (lambda ds: {"meta": np.array([{"a": 1}], dtype=object)}, "unreadable npz"),
        (lambda ds: {"meta": np.array(json.dumps({**ds.meta, "speed_changes": [None]}))}, "meta.speed_changes must list"),
        (lambda ds: {"meta": np.array(json.dumps({**ds.meta, "speed_changes": [{"to": 2.0}] * 8}))},
         "meta.speed_changes must list"),
    ],
)
def test_load_rejects_each_defect_naming_file_and_key(tmp_path, change, match):
    path = _corrupt(tmp_path, **change(_good(tmp_path)))
    with pytest.raises(DataFormatError, match=match) as info:
        load_dataset(path)
    assert str(path) in str(info.value)


def test_padding_that_is_not_a_repeat_is_rejected(tmp_path):
    ds = _good(tmp_path)
    i = int(np.argmin(ds.mask.sum(axis=1)))
    joints = ds.joints.copy()
    joints[i, -1] += 1
    with pytest.raises(DataFormatError, match="key 'joints' is not the last real step repeated"):
        load_dataset(_corrupt(tmp_path, joints=joints))


# --- bad sources and configs: error, nothing written ----------------------------------


def _assert_nothing_written(cfg):
    assert not Path(cfg.output_dir).exists()


def test_sources_of_different_lengths(raw, tmp_path):
    write_episode(raw / "slow" / "episode_009.npz", make_episode(35, 0))
    cfg = small_config(tmp_path)
    with pytest.raises(DataFormatError, match=r"slow/episode_009.npz: 35 steps but episode_000.npz has 40"):
        write_datasets(build_datasets(cfg), cfg.output_dir)
    _assert_nothing_written(cfg)


def test_sources_of_different_image_sizes(raw, tmp_path):
    write_episode(raw / "manual" / "episode_009.npz", make_episode(40, 0, h=5))
    cfg = small_config(tmp_path)
    with pytest.raises(DataFormatError, match=r"manual/episode_009.npz: images of size \[5, 24, 3\]"):
        build_datasets(cfg)


def test_empty_and_missing_source_sets(raw, tmp_path):
    (raw / "empty").mkdir()
    with pytest.raises(DataFormatError, match=r"raw/empty: no teaching logs \(\*.npz\) for augment.test"):
        build_datasets(small_config(tmp_path, test=DatasetSpec("empty")))
    with pytest.raises(UpstreamMissingError, match="raw/nothing not found: run the 'teach' stage"):
        build_datasets(small_config(tmp_path, proposed=DatasetSpec("nothing")))


def test_in_memory_episodes_give_the_same_dataset(raw, tmp_path):
    files = sorted((raw / "slow").glob("*.npz"))
    spec = DatasetSpec("slow", (1.0, 1.5), (0, -3))
    a = build_dataset("p", spec, load_sources(raw / "slow"), length=40)
    b = build_dataset("p", spec, SourceSet.from_episodes(files, [make_episode(40, s) for s in range(3)]), length=40)
    for key in KEYS[:-1]:
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    with pytest.raises(DataFormatError, match=r"b.npz: 30 steps but a.npz has 40"):
        SourceSet.from_episodes(["a.npz", "b.npz"], [make_episode(40), make_episode(30)])


def test_fps_mismatch_names_the_file(raw, tmp_path):
    ep = make_episode(40, 7)
    ep.meta["fps"] = 30
    write_episode(raw / "slow" / "episode_007.npz", ep)
    with pytest.raises(DataFormatError, match=r"episode_007.npz: meta.fps is 30 but augment.fps is 10"):
        build_datasets(small_config(tmp_path))


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"test": DatasetSpec("slow", (0.9,), (0,))}, r"augment.test.speed_ratios: speed ratio 0.9 < 1"),
        ({"proposed": DatasetSpec("slow", (1.0, 1.0), (0,))}, r"augment.proposed.speed_ratios: duplicate entry"),
        ({"proposed": DatasetSpec("slow", (39.5,), (0,))}, r"augment.proposed.speed_ratios: speed ratio 39.5 leaves 2"),
        ({"proposed": DatasetSpec("slow", (40.0,), (0,))}, r"augment.proposed.speed_ratios: speed ratio 40 leaves 1 of 40"),
        ({"test": DatasetSpec("slow", (2.0,), (-20,))}, r"augment.test.delay_steps: delay -20 trims 20 steps from a sequence of 20"),
        ({"length": 30}, r"augment.length: target length 30 is shorter than a sequence of 40"),
        ({"length": 1}, r"augment.length: must be an integer >= 2"),
        ({"fps": 0}, r"augment.fps: must be a positive number"),
    ],
)
def test_bad_config_names_the_key_and_writes_nothing(raw, tmp_path, kw, match):
    cfg = small_config(tmp_path, **kw)
    if "leaves 2" in match:  # 39.5 keeps steps 0 and 39: allowed
        assert len(build_datasets(cfg)["proposed"]) == 3
        return
    with pytest.raises(ConfigError, match=match):
        write_datasets(build_datasets(cfg), cfg.output_dir)
    _assert_nothing_written(cfg)


# --- the stage --------------------------------------------------------------------------


def _run_stage(tmp_path, raw, *overrides):
    """Run the stage as DVC does: Hydra app on a composed params file (here: only its augment node)."""
    import yaml

    conf = Path(__file__).parents[2] / "conf" / "augment" / "default.yaml"
    augment = yaml.safe_load(conf.read_text())
    augment.update(input_dir=str(raw), output_dir=str(tmp_path / "datasets"), figure=str(tmp_path / "fig" / "augmentation.png"))
    augment["length"] = 40
    augment["proposed"]["delay_steps"] = [0, 4, 8]
    (tmp_path / "params.yaml").write_text(yaml.safe_dump({"seed": 0, "augment": augment}))
    cmd = [
        sys.executable, "-m", "movgrasp.augment", "--config-dir", str(tmp_path), "--config-name", "params",
        "hydra.run.dir=.", "hydra.output_subdir=null", "hydra/job_logging=disabled", "hydra/hydra_logging=disabled",
        *overrides,
    ]
    return subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)


def test_stage_writes_three_datasets_summary_and_figure(raw, tmp_path):
    result = _run_stage(tmp_path, raw)
    assert result.returncode == 0, result.stderr
    out = tmp_path / "datasets"
    summary = json.loads((out / "summary.json").read_text())["datasets"]
    assert {k: (v["sequences"], v["length"]) for k, v in summary.items()} == {
        "proposed": (27, 40), "conventional": (4, 40), "test": (12, 40)
    }
    assert len(load_dataset(out / "proposed.npz")) == 27
    png = (tmp_path / "fig" / "augmentation.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (tmp_path / "outputs").exists()


def test_stage_bad_config_is_one_line_exit_2_nothing_written(raw, tmp_path):
    result = _run_stage(tmp_path, raw, "augment.test.speed_ratios=[0.5,1.5]")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert lines == [lines[-1]] and lines[0].startswith("movgrasp augment: error: augment.test.speed_ratios: speed ratio 0.5 < 1")
    assert not (tmp_path / "datasets").exists() and not (tmp_path / "fig").exists()
