"""Fuzzing the three readers with hypothesis: only documented errors, never a crash or a hang.

Raw logs (``read_episode``) and datasets (``load_dataset``) get arbitrary bytes, arbitrary
arrays under the right keys, and headers claiming any shape; trials tables
(``read_trials``) get arbitrary bytes and arbitrary CSV text. Anything but a
:class:`~movgrasp.errors.DataFormatError` fails the test; a hang fails by the per-test timeout.
(Bit flips and cuts of a good raw log: tests/data/test_episode.py.)
"""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from movgrasp.analysis.trials import read_trials
from movgrasp.data.dataset import KEYS as DATASET_KEYS
from movgrasp.data.dataset import load_dataset
from movgrasp.data.episode import read_episode
from movgrasp.errors import DataFormatError
from movgrasp.vocabulary import TRIAL_COLUMNS

from faultkit import make_dataset

# No per-example deadline (the test machine is shared and its timing noisy); a hang is
# caught by the per-test timeout instead.
FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                        HealthCheck.too_slow])
pytestmark = pytest.mark.timeout(300)


@pytest.fixture(autouse=True)
def _gradual_underflow():
    """Training elsewhere in the session sets torch's flush-to-zero mode; hypothesis's
    float strategies need IEEE subnormals, so it is off while these examples run."""
    import torch

    torch.set_flush_denormal(False)
    yield

EPISODE_KEYS = ("images", "joints", "commands", "timestamps", "meta")

dtypes = st.sampled_from([np.uint8, np.int32, np.int64, np.float16, np.float32, np.float64, np.bool_, "<U8"])
arrays = hnp.arrays(dtype=dtypes, shape=hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=6),
                    elements=None)
shapes = st.lists(st.integers(0, 10**12), min_size=0, max_size=4).map(tuple)


def _npz(members: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **members)
    return buf.getvalue()


def _hostile_npz(members: dict[str, tuple[tuple[int, ...], str]], payload: bytes) -> bytes:
    """An npz whose npy headers claim ``shape`` and ``dtype`` but whose data is ``payload``."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as archive:
        for name, (shape, dtype) in members.items():
            head = io.BytesIO()
            np.lib.format.write_array_header_1_0(
                head, {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)), "fortran_order": False, "shape": shape})
            archive.writestr(f"{name}.npy", head.getvalue() + payload)
    return buf.getvalue()


def _only_documented(reader, path) -> None:
    try:
        reader(path)
    except DataFormatError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)


# --------------------------------------------------------------------------- raw logs


@FUZZ
@given(data=st.binary(max_size=4096))
def test_fuzz_episode_reader_bytes(tmp_path, data):
    path = tmp_path / "fuzz.npz"
    path.write_bytes(data)
    with pytest.raises(DataFormatError):
        read_episode(path)


@FUZZ
@given(members=st.dictionaries(st.sampled_from(EPISODE_KEYS), arrays, min_size=3))
def test_fuzz_episode_reader_arrays(tmp_path, members):
    path = tmp_path / "fuzz.npz"
    path.write_bytes(_npz(members))
    _only_documented(read_episode, path)


@FUZZ
@given(shape=shapes, dtype=dtypes, payload=st.binary(max_size=256))
def test_fuzz_episode_reader_headers(tmp_path, shape, dtype, payload):
    members = {key: (shape, dtype) for key in EPISODE_KEYS}
    path = tmp_path / "fuzz.npz"
    path.write_bytes(_hostile_npz(members, payload))
    with pytest.raises(DataFormatError):
        read_episode(path)


# --------------------------------------------------------------------------- datasets


@FUZZ
@given(data=st.binary(max_size=4096))
def test_fuzz_dataset_reader_bytes(tmp_path, data):
    path = tmp_path / "fuzz.npz"
    path.write_bytes(data)
    with pytest.raises(DataFormatError):
        load_dataset(path)


_GOOD = make_dataset()


@FUZZ
@given(replace=st.dictionaries(st.sampled_from(DATASET_KEYS[:-1]), arrays, min_size=1, max_size=3),
       meta=st.one_of(st.none(), st.recursive(st.none() | st.booleans() | st.integers() | st.text(max_size=5),
                                               lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=5), c, max_size=3),
                                               max_leaves=8)))
def test_fuzz_dataset_reader_arrays(tmp_path, replace, meta):
    members = {key: getattr(_GOOD, key) for key in DATASET_KEYS[:-1]}
    members.update(replace)
    members["meta"] = np.array(json.dumps(_GOOD.meta if meta is None else meta))
    path = tmp_path / "fuzz.npz"
    path.write_bytes(_npz(members))
    _only_documented(load_dataset, path)


@FUZZ
@given(shape=shapes, dtype=dtypes, payload=st.binary(max_size=256))
def test_fuzz_dataset_reader_headers(tmp_path, shape, dtype, payload):
    path = tmp_path / "fuzz.npz"
    path.write_bytes(_hostile_npz({key: (shape, dtype) for key in DATASET_KEYS}, payload))
    with pytest.raises(DataFormatError):
        load_dataset(path)


# --------------------------------------------------------------------------- trials tables

cell = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=8)
good_cells = {
    "method": st.sampled_from(["proposed", "conventional", ""]), "model": st.sampled_from(["lstm", "x y"]),
    "seed": st.sampled_from(["0", "1.5", "-3", "1e400"]), "task": st.sampled_from(["table1", "juggling"]),
    "condition": st.sampled_from(["fixed-50", "step-50-100", "random", "fixed-200"]),
    "lane": st.sampled_from(["A", "B", "Z"]), "positions": st.sampled_from(["taught", "untaught"]),
    "object": st.sampled_from(["red_cylinder", ""]), "trial": st.sampled_from(["0", "nan"]),
    "trial_seed": st.sampled_from(["100000", "inf"]), "success": st.sampled_from(["0", "1", "2"]),
    "failure": st.sampled_from(["", "late", "tired"]), "grasp_time": st.sampled_from(["", "3.1", "inf", "x"]),
    "episode_time": st.sampled_from(["14.0", "", "-inf"]), "backend": st.sampled_from(["sim", "hardware", "gpu"]),
}
rows = st.fixed_dictionaries({c: st.one_of(good_cells[c], cell) for c in TRIAL_COLUMNS})


@FUZZ
@given(data=st.binary(max_size=2048))
def test_fuzz_trials_reader_bytes(tmp_path, data):
    path = tmp_path / "trials.csv"
    path.write_bytes(data)
    with pytest.raises(DataFormatError):
        read_trials(path)


@FUZZ
@given(text=st.text(alphabet=st.sampled_from(list(',"\n\r\t ab1.-') + ["\x00", "é"]), max_size=400))
def test_fuzz_trials_reader_csv_text(tmp_path, text):
    path = tmp_path / "trials.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(DataFormatError):
        read_trials(path)


@FUZZ
@given(table=st.lists(rows, min_size=0, max_size=4), drop=st.sets(st.sampled_from(TRIAL_COLUMNS), max_size=2))
def test_fuzz_trials_reader_rows(tmp_path, table, drop):
    import csv

    columns = [c for c in TRIAL_COLUMNS if c not in drop]
    path = tmp_path / "trials.csv"
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        for row in table:
            writer.writerow([row[c] for c in columns])
    _only_documented(read_trials, path)
