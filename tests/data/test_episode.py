"""The raw teaching log round-trips, and every documented defect gives its error."""

from __future__ import annotations

import io
import json
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from movgrasp.data.episode import MAX_STEPS, Episode, read_episode, write_episode
from movgrasp.errors import DataFormatError


def make_episode(steps: int = 12, seed: int = 0) -> Episode:
    rng = np.random.default_rng(seed)
    return Episode(
        images=rng.integers(0, 256, size=(steps, 64, 128, 3), dtype=np.uint8),
        joints=rng.normal(size=(steps, 5)).astype(np.float32),
        commands=rng.normal(size=(steps, 5)).astype(np.float32),
        timestamps=np.arange(steps, dtype=np.float64) / 10.0,
        meta={"source": "sim", "lane": "A", "fps": 10},
    )


def arrays_of(episode: Episode) -> dict[str, np.ndarray]:
    return {
        "images": episode.images,
        "joints": episode.joints,
        "commands": episode.commands,
        "timestamps": episode.timestamps,
        "meta": np.array(json.dumps(episode.meta)),
    }


def test_round_trip_is_exact(tmp_path):
    episode = make_episode()
    path = write_episode(tmp_path / "ep.npz", episode)
    back = read_episode(path)
    for key in ("images", "joints", "commands", "timestamps"):
        np.testing.assert_array_equal(getattr(back, key), getattr(episode, key))
        assert getattr(back, key).dtype == getattr(episode, key).dtype
    assert back.meta == episode.meta
    # Plain numpy without pickles reads it too.
    with np.load(path, allow_pickle=False) as data:
        assert set(data.files) == {"images", "joints", "commands", "timestamps", "meta"}


def test_same_episode_gives_same_bytes(tmp_path):
    a = write_episode(tmp_path / "a.npz", make_episode())
    b = write_episode(tmp_path / "b.npz", make_episode())
    assert a.read_bytes() == b.read_bytes()


def _write_raw(path, arrays):
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(
    "defect, key",
    [
        ("missing", "joints"),
        ("nan", "joints"),
        ("inf", "commands"),
        ("dtype", "images"),
        ("dtype", "timestamps"),
        ("shape", "joints"),
        ("shape", "images"),
        ("length", "commands"),
        ("meta-json", "meta"),
    ],
)
def test_defects_name_file_and_key(tmp_path, defect, key):
    arrays = arrays_of(make_episode())
    if defect == "missing":
        del arrays[key]
    elif defect == "nan":
        arrays[key] = arrays[key].copy()
        arrays[key][3, 1] = np.nan
    elif defect == "inf":
        arrays[key] = arrays[key].copy()
        arrays[key][0, 0] = np.inf
    elif defect == "dtype":
        arrays[key] = arrays[key].astype(np.float16 if key == "images" else np.float32)
    elif defect == "shape":
        arrays[key] = arrays[key][..., :3] if key == "joints" else arrays[key][:, :32]
    elif defect == "length":
        arrays[key] = arrays[key][:-1]
    elif defect == "meta-json":
        arrays[key] = np.array("{not json")
    path = _write_raw(tmp_path / "bad.npz", arrays)
    with pytest.raises(DataFormatError) as err:
        read_episode(path)
    message = str(err.value)
    assert str(path) in message and f"'{key}'" in message
    assert "\n" not in message


@pytest.mark.parametrize(
    "field, value",
    [
        ("lane", "Z"),
        ("object", "red_teapot"),
        ("belt_rpm", -50),
        ("belt_rpm", 0),
        ("belt_rpm", "75"),
        ("fps", 0),
        ("fps", -10.0),
        ("belt_profile", {"kind": "sawtooth", "rpm": 50}),
        ("belt_profile", "fixed-50"),
    ],
)
def test_bad_meta_field_names_file_key_and_field(tmp_path, field, value):
    arrays = arrays_of(make_episode())
    meta = {"source": "sim", "lane": "A", "fps": 10, field: value}
    arrays["meta"] = np.array(json.dumps(meta))
    path = _write_raw(tmp_path / "bad.npz", arrays)
    with pytest.raises(DataFormatError) as err:
        read_episode(path)
    message = str(err.value)
    assert str(path) in message and "'meta'" in message and f"'{field}'" in message
    assert "\n" not in message


def test_good_and_absent_meta_fields_are_accepted(tmp_path):
    full = {"source": "sim", "lane": "E", "object": "silver_can", "belt_rpm": 75, "fps": 10.0,
            "belt_profile": {"kind": "step", "rpm_from": 50, "rpm_to": 100, "at_s": 3.0}}
    hardware = {"source": "hardware", "lane": "B", "object": "red_cylinder", "seed": None, "fps": 1 / 0.1}
    for k, meta in enumerate((full, hardware, {}, {"source": "hardware", "belt_rpm": 37.5})):
        episode = make_episode()
        episode.meta = meta
        assert read_episode(write_episode(tmp_path / f"ok{k}.npz", episode)).meta == meta


def test_meta_vocabulary_matches_the_twin():
    from movgrasp.data import episode
    from movgrasp.world.objects import OBJECTS
    from movgrasp.world.profiles import KINDS

    assert set(episode.META_OBJECTS) == set(OBJECTS)
    assert episode.META_PROFILE_KINDS == KINDS


def test_truncated_file(tmp_path):
    good = write_episode(tmp_path / "good.npz", make_episode())
    bad = tmp_path / "truncated.npz"
    bad.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(DataFormatError, match="truncated.npz"):
        read_episode(bad)


def test_not_an_npz(tmp_path):
    path = tmp_path / "notes.npz"
    path.write_text("hello")
    with pytest.raises(DataFormatError, match="not an .npz"):
        read_episode(path)


def test_missing_file(tmp_path):
    with pytest.raises(DataFormatError, match="no such file"):
        read_episode(tmp_path / "absent.npz")


class _Boom:
    def __reduce__(self):  # executed only if someone unpickles it
        return (exec, ("raise SystemExit('pickle executed')",))


def test_pickled_object_array_is_refused_not_executed(tmp_path):
    arrays = arrays_of(make_episode())
    arrays["meta"] = np.array([_Boom()], dtype=object)
    path = tmp_path / "pickled.npz"
    np.savez(path, **arrays)
    with pytest.raises(DataFormatError, match="'meta'.*pickle"):
        read_episode(path)


def test_zero_step_episode(tmp_path):
    arrays = {key: value[:0] for key, value in arrays_of(make_episode()).items() if key != "meta"}
    path = _write_raw(tmp_path / "empty.npz", {**arrays, "meta": np.array("{}")})
    with pytest.raises(DataFormatError, match="0 steps"):
        read_episode(path)


def test_absurd_length_is_refused_before_loading(tmp_path):
    """A header that claims 10,000 steps is refused from the header alone."""
    steps = 10_000
    assert steps > MAX_STEPS
    arrays = arrays_of(make_episode(steps=2))
    arrays["images"] = np.zeros((steps, 64, 128, 3), dtype=np.uint8)
    arrays["joints"] = np.zeros((steps, 5), np.float32)
    arrays["commands"] = np.zeros((steps, 5), np.float32)
    arrays["timestamps"] = np.arange(steps, dtype=np.float64) / 10
    path = _write_raw(tmp_path / "long.npz", arrays)
    with pytest.raises(DataFormatError, match="at most"):
        read_episode(path)


def test_write_refuses_invalid_episode_and_leaves_nothing(tmp_path):
    episode = make_episode()
    episode.joints[0, 0] = np.nan
    with pytest.raises(DataFormatError):
        write_episode(tmp_path / "x.npz", episode)
    assert list(tmp_path.iterdir()) == []


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(min_size=0, max_size=4096))
def test_fuzz_arbitrary_bytes_give_only_documented_errors(tmp_path, data):
    path = tmp_path / "fuzz.npz"
    path.write_bytes(data)
    with pytest.raises(DataFormatError):
        read_episode(path)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    cut=st.integers(min_value=0, max_value=10_000),
    flip=st.integers(min_value=0, max_value=10_000),
)
def test_fuzz_corrupted_archives(tmp_path, cut, flip):
    good = io.BytesIO()
    np.savez(good, **arrays_of(make_episode(steps=4)))
    raw = bytearray(good.getvalue())
    raw[flip % len(raw)] ^= 0xFF
    raw = raw[: max(1, len(raw) - cut)]
    path = tmp_path / "corrupt.npz"
    path.write_bytes(bytes(raw))
    try:
        read_episode(path)
    except DataFormatError:
        pass
