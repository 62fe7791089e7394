"""Reading and validating ``trials.csv`` files (written by the ``evaluate`` stage).

One row per closed-loop trial (paper section V-A: 10 trials per cell; ours are
configurable). Columns and allowed values are the project's trials contract; anything
else is refused with :class:`~movgrasp.errors.DataFormatError` naming the file, the
line and the column, so a table is never built from a misread file.
"""

from __future__ import annotations

import io
import math
import re
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import pandas as pd

from movgrasp.errors import DataFormatError, UpstreamMissingError
from movgrasp.vocabulary import (
    CONDITIONS, FAILURE_LABELS, LANES, TASKS, TAUGHT_LANES, TAUGHT_TOLERANCE_M, TRIAL_COLUMNS, position_label, positions_of,
)

POSITIONS: tuple[str, ...] = ("taught", "untaught")
BACKENDS: tuple[str, ...] = ("sim", "hardware")
_CONDITION = re.compile(r"^(fixed-\d+(\.\d+)?|step-\d+(\.\d+)?-\d+(\.\d+)?|random)$")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
#: A start position in metres as the ``lane`` column holds it (:func:`movgrasp.vocabulary.position_label`).
_POSITION = re.compile(r"^0\.\d{1,4}$")
#: Extra column added by the reader: the file each row came from.
SOURCE_COLUMN = "source"
_KEY = ("method", "model", "seed", "task", "condition", "lane", "object", "trial")


def _fail(path: Path, message: str) -> DataFormatError:
    return DataFormatError(f"{path}: {message}")


def _int_column(frame: pd.DataFrame, column: str, path: Path) -> pd.Series:
    values = pd.to_numeric(frame[column], errors="coerce")
    bad = values.isna() | (values != values.round())
    if bad.any():
        row = int(bad.to_numpy().nonzero()[0][0])
        raise _fail(path, f"line {row + 2}: column {column!r} must be an integer, got {frame[column].iloc[row]!r}")
    return values.astype("int64")


def _float_column(frame: pd.DataFrame, column: str, path: Path, allow_empty: bool) -> pd.Series:
    text = frame[column]
    empty = text == ""
    values = pd.to_numeric(text.where(~empty, "nan"), errors="coerce")
    bad = (values.isna() & ~empty) | (empty & (not allow_empty))
    bad |= values.apply(lambda v: math.isinf(v) if isinstance(v, float) else False)
    if bad.any():
        row = int(bad.to_numpy().nonzero()[0][0])
        what = "a number or empty" if allow_empty else "a finite number"
        raise _fail(path, f"line {row + 2}: column {column!r} must be {what}, got {text.iloc[row]!r}")
    return values.astype("float64")


def _check_allowed(frame: pd.DataFrame, column: str, allowed: Iterable[str], path: Path) -> None:
    allowed = tuple(allowed)
    bad = ~frame[column].isin(allowed)
    if bad.any():
        row = int(bad.to_numpy().nonzero()[0][0])
        shown = ", ".join(repr(a) for a in allowed)
        raise _fail(path, f"line {row + 2}: column {column!r} has unknown value {frame[column].iloc[row]!r} (allowed: {shown})")


def is_position(lane: str) -> bool:
    """True for a ``lane`` value that is a start position in metres (``"0.1575"``), not a lane letter."""
    return bool(_POSITION.match(lane)) and position_label(float(lane)) == lane


def read_trials(
    path: str | Path, taught_lanes: Sequence[str] = TAUGHT_LANES, lanes_y: Mapping[str, float] | None = None
) -> pd.DataFrame:
    """Read one ``trials.csv`` and validate it against the trials contract.

    Returns a DataFrame with typed columns (``seed``, ``trial``, ``trial_seed``,
    ``success`` int; ``grasp_time`` float with NaN for empty; ``episode_time`` float)
    plus a ``source`` column holding ``path``. ``lane`` is a lane letter or a start position in
    metres (``0.1575``, the generalisation task's). ``positions`` must agree with ``lane``
    (``taught_lanes`` are taught, every other lane untaught; a position in metres is taught within
    :data:`movgrasp.vocabulary.TAUGHT_TOLERANCE_M` of a taught lane's ``lanes_y``, the world's
    ``world.lanes``; without ``lanes_y`` the ``positions`` of such rows are taken as written).
    """
    path = Path(path)
    if not path.is_file():
        raise UpstreamMissingError(str(path), "evaluate")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise _fail(path, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    if not text.strip():
        raise _fail(path, "file is empty (expected a header and one row per trial)")
    try:
        frame = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False, na_filter=False)
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise _fail(path, f"not a readable CSV ({' '.join(str(exc).split())})") from None
    columns = [str(c) for c in frame.columns]
    unknown = [c for c in columns if c not in TRIAL_COLUMNS]
    missing = [c for c in TRIAL_COLUMNS if c not in columns]
    if unknown:
        raise _fail(path, f"unknown column(s) {unknown}; allowed: {list(TRIAL_COLUMNS)}")
    if missing:
        raise _fail(path, f"missing column(s) {missing}")
    if len(set(columns)) != len(columns):
        raise _fail(path, "duplicate column names in the header")
    if frame.empty:
        raise _fail(path, "has a header but no trials")
    frame = frame[list(TRIAL_COLUMNS)].copy()
    for column in ("method", "model", "object"):
        bad = ~frame[column].str.match(_NAME)
        if bad.any():
            row = int(bad.to_numpy().nonzero()[0][0])
            raise _fail(path, f"line {row + 2}: column {column!r} must be a non-empty name, got {frame[column].iloc[row]!r}")
    _check_allowed(frame, "task", TASKS, path)
    _check_allowed(frame, "positions", POSITIONS, path)
    _check_allowed(frame, "lane", LANES + tuple(lane for lane in frame["lane"].unique() if is_position(lane)), path)
    _check_allowed(frame, "failure", ("",) + FAILURE_LABELS, path)
    _check_allowed(frame, "backend", BACKENDS, path)
    _check_allowed(frame, "success", ("0", "1"), path)
    bad = ~frame["condition"].str.match(_CONDITION)
    if bad.any():
        row = int(bad.to_numpy().nonzero()[0][0])
        raise _fail(path, f"line {row + 2}: column 'condition' has unknown value {frame['condition'].iloc[row]!r} "
                          "(allowed: fixed-<rpm>, step-<rpm>-<rpm>, random)")
    bad = (frame["task"] == "table1") & ~frame["condition"].isin(CONDITIONS)
    if bad.any():
        row = int(bad.to_numpy().nonzero()[0][0])
        raise _fail(path, f"line {row + 2}: task 'table1' has condition {frame['condition'].iloc[row]!r}, "
                          f"not one of Table I's {list(CONDITIONS)}")
    taught_y = [float(lanes_y[lane]) for lane in taught_lanes] if lanes_y is not None else None
    expected = frame["lane"].map(
        lambda lane: positions_of(lane, taught_lanes, taught_y or ()) if lane in LANES or taught_y is not None else None)
    bad = expected.notna() & (expected != frame["positions"])
    if bad.any():
        row = int(bad.to_numpy().nonzero()[0][0])
        raise _fail(path, f"line {row + 2}: lane {frame['lane'].iloc[row]!r} is {expected.iloc[row]!r} "
                          f"(taught lanes {list(taught_lanes)}, in metres within {TAUGHT_TOLERANCE_M * 1000:g} mm of one) but positions is "
                          f"{frame['positions'].iloc[row]!r}")
    for column in ("seed", "trial", "trial_seed", "success"):
        frame[column] = _int_column(frame, column, path)
    frame["grasp_time"] = _float_column(frame, "grasp_time", path, allow_empty=True)
    frame["episode_time"] = _float_column(frame, "episode_time", path, allow_empty=False)
    bad = (frame["success"] == 1) & (frame["failure"] != "")
    if bad.any():
        row = int(bad.to_numpy().nonzero()[0][0])
        raise _fail(path, f"line {row + 2}: a successful trial carries failure label {frame['failure'].iloc[row]!r}")
    dup = frame.duplicated(list(_KEY), keep=False)
    if dup.any():
        row = int(dup.to_numpy().nonzero()[0][0])
        raise _fail(path, f"line {row + 2}: trial listed twice (same {', '.join(_KEY)})")
    frame[SOURCE_COLUMN] = str(path)
    return frame.reset_index(drop=True)


def read_trials_files(
    paths: Sequence[str | Path], taught_lanes: Sequence[str] = TAUGHT_LANES, allow_duplicates: bool = False,
    lanes_y: Mapping[str, float] | None = None,
) -> pd.DataFrame:
    """Read and concatenate several trials files.

    The same trial in two files is an error unless ``allow_duplicates`` (a sweep whose
    jobs evaluate one policy under different settings; see :func:`has_collisions`).
    """
    if not paths:
        raise DataFormatError("no trials files given")
    frames = [read_trials(p, taught_lanes, lanes_y) for p in paths]
    trials = pd.concat(frames, ignore_index=True)
    dup = trials.duplicated(list(_KEY), keep=False)
    if dup.any() and not allow_duplicates:
        files = sorted(trials.loc[dup, SOURCE_COLUMN].unique())
        first = trials.loc[dup].iloc[0]
        raise DataFormatError(
            f"{files[0]} and {files[-1]} hold the same trial ({first['method']}-{first['model']} seed {first['seed']}, "
            f"{first['task']} {first['condition']} lane {first['lane']} trial {first['trial']}); "
            "each run must be evaluated into one trials file"
        )
    return trials


def find_trials(root: str | Path) -> list[Path]:
    """Every ``trials.csv`` below ``root`` (e.g. a Hydra sweep folder), sorted, hidden folders skipped."""
    root = Path(root)
    if not root.is_dir():
        raise UpstreamMissingError(str(root), "evaluate")
    found = [p for p in root.rglob("trials.csv") if not any(part.startswith(".") for part in p.relative_to(root).parts)]
    return sorted(found)


def labelled_folders(items: Sequence[str], required: Sequence[str] = ("results",)) -> list[tuple[str, Path]]:
    """``LABEL=FOLDER`` arguments (the design-study scripts' ``--folder``) as (label, folder) pairs.

    Each folder must hold the ``required`` subfolders (a run folder as the pipeline lays it out);
    raises ValueError naming the argument otherwise.
    """
    out = []
    for item in items:
        label, sep, folder = item.partition("=")
        if not sep or not label or not folder:
            raise ValueError(f"--folder {item!r}: expected LABEL=FOLDER")
        if not all((Path(folder) / name).is_dir() for name in required):
            names = " and ".join(f"{name}/" for name in required)
            raise ValueError(f"--folder {item!r}: {folder} has no {names} folder{'s' if len(required) > 1 else ''}")
        out.append((label, Path(folder)))
    return out


def has_collisions(trials: pd.DataFrame) -> bool:
    """True when two files hold the same trial key (e.g. sweep jobs evaluating one policy twice)."""
    return bool(trials.duplicated(list(_KEY)).any())
