"""Speed and phase augmentation of teaching logs in the time direction (paper, section III-A).

From one demonstration taught at the slowest belt speed the paper makes sequences in
which the object and the arm move faster (down-sampling, Fig. 2 (a)) and arrive later or
earlier (padding or trimming at t = 0, Fig. 2 (b)); section IV-B combines speed ratios
{1.0, 1.5, 2.0} with delays {0, +10, +20} steps over three demonstrations (27 sequences).

Every augmented sequence is a *re-indexing* of the source steps: this module works on
integer step indices only, and images, joints and commands are later gathered at the
same indices. No image is ever interpolated, and there is no up-sampling (ratio < 1),
because images cannot be up-sampled faithfully (section III-A).

The rules, for a source of ``T`` steps recorded at ``fps`` (10 Hz):

* **speed** (:func:`speed_indices`): ratio ``r >= 1`` keeps source steps
  ``floor(k * r)`` for ``k = 0, 1, ...`` while ``< T``. ``r`` is taken as the exact
  rational number of its decimal notation (``1.5`` is 3/2, ``1.1`` is 11/10, never the
  binary float just below), so ``1.5 -> 0, 1, 3, 4, 6, 7, ...``, ``2 -> 0, 2, 4, ...``,
  ``1.25 -> 0, 1, 2, 3, 5, 6, 7, 8, 10, ...``. Output step k is played at ``k / fps``
  seconds: the timestamps are rewritten to the fps grid.
* **phase** (:func:`phase_indices`): a delay ``d > 0`` puts ``d`` copies of the first
  step in front (the object arrives ``d`` steps later); ``d < 0`` drops the first
  ``|d|`` steps (it arrives earlier). The delay counts output steps, after the speed change.
* **length** (:func:`pad_to_length`): every sequence is brought to one length by
  repeating its last step; a mask is True on the real steps (including the delay's copies
  of the first step) and False on the end padding. A delay may push the end of a
  sequence past the length; with ``crop_delayed_tail`` those steps (at most ``d``) are
  dropped — the delay shifts the demonstration inside a fixed window, as in Fig. 2 (b) —
  otherwise that is an error.
* **grid** (:func:`augmentation_grid`): the Cartesian product of sources × speed ratios ×
  delays, in that nesting order, each entry recording its source, ratio and delay.
* **speed change** (:func:`change_indices`; this project's extension, off in the paper
  config): the rate switches from ``r1`` to ``r2`` within one sequence. Source position
  ``s`` advances by ``r1`` per output step until it reaches the change step ``c``, then by
  ``r2``; step ``k`` plays source step ``floor(s_k)``. The object then moves at ``50 r1`` rpm,
  then at ``50 r2`` rpm, and the demonstrated arm speeds up or slows down with it, as a
  belt step does (Table I's ``step-50-100``, ``step-100-50``). ``c`` lies ``lead`` seconds of
  belt time before the demonstration closes the gripper: ``c = g - r1 * lead * fps``, ``g``
  the source step of the grasp, as the twin places a step ``step_before_arrival_s``
  before the object arrives. The grid adds sources × changes × leads × delays after the
  fixed-ratio entries of each source.

* **joint timing** (:func:`joint_steps`; this project's option, ``augment.joint_timing``,
  off in the paper config): down-sampling keeps the source's measured joints of each kept
  step, where the slow arm had already followed the commands of the skipped steps. At ratio
  2 they lie half-way between the previous and the current command, while an arm that runs
  the sped-up sequence reads, one control period after a command, about that command (the
  twin's servo settles within a step). ``after_previous_command`` takes each step's joints
  from one source step after the previous kept step instead, as the arm would read them; at
  ratio 1 that is the kept step itself, so the data do not change there. Images and commands
  stay at the kept steps.

All functions are pure numpy and raise :class:`movgrasp.errors.ConfigError` whose
message names the config key (``key=`` argument) and what is allowed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Sequence

import numpy as np

from movgrasp.configs import config_from_mapping
from movgrasp.errors import ConfigError

#: A sequence needs at least this many real steps to carry a motion (and a next-step target).
MIN_STEPS = 2


def exact_ratio(speed_ratio: float, key: str = "speed_ratio") -> Fraction:
    """The speed ratio as an exact fraction of its shortest decimal notation.

    ``Fraction(repr(float))`` recovers what a user wrote in YAML (``1.1`` -> 11/10) instead
    of the binary float (``1.1`` -> 1.100000000000000088...), so ``floor(k * r)`` never
    lands one step off at an exact multiple.
    """
    if isinstance(speed_ratio, bool) or not isinstance(speed_ratio, (int, float, Fraction, np.integer, np.floating)):
        raise ConfigError(f"{key}: speed ratio must be a number >= 1, got {speed_ratio!r}")
    if isinstance(speed_ratio, Fraction):
        ratio = speed_ratio
    else:
        value = float(speed_ratio)
        if not math.isfinite(value):
            raise ConfigError(f"{key}: speed ratio must be a finite number >= 1, got {speed_ratio!r}")
        ratio = Fraction(repr(value))
    if ratio < 1:
        raise ConfigError(
            f"{key}: speed ratio {float(ratio):g} < 1 is not allowed: only down-sampling (ratio >= 1) "
            "is possible, images cannot be up-sampled (paper III-A)"
        )
    return ratio


def speed_indices(n_steps: int, speed_ratio: float, key: str = "speed_ratio") -> np.ndarray:
    """Source steps kept at ``speed_ratio``: ``floor(k * r)`` for ``k = 0, 1, ...`` while ``< n_steps``.

    Returns int64 ``[ceil(n_steps / r)]``. Raises :class:`ConfigError` (naming ``key``)
    for ``r < 1`` or when fewer than :data:`MIN_STEPS` steps would remain.
    """
    ratio = exact_ratio(speed_ratio, key)
    n_steps = int(n_steps)
    # k * p // q < n  <=>  k < n * q / p  <=>  k <= ceil(n * q / p) - 1
    p, q = ratio.numerator, ratio.denominator
    count = -(-n_steps * q // p)
    if count < MIN_STEPS:
        raise ConfigError(
            f"{key}: speed ratio {float(ratio):g} leaves {count} of {n_steps} steps; "
            f"at least {MIN_STEPS} must remain (use a ratio < {n_steps / (MIN_STEPS - 1):g})"
        )
    k = np.arange(count, dtype=np.int64)
    return (k * p) // q


def phase_indices(indices: np.ndarray, delay_steps: int, key: str = "delay_steps") -> np.ndarray:
    """Shift ``indices`` in time: ``d > 0`` prepends ``d`` copies of the first, ``d < 0`` drops ``|d|``.

    Raises :class:`ConfigError` (naming ``key``) when the trim leaves fewer than
    :data:`MIN_STEPS` steps.
    """
    if isinstance(delay_steps, bool) or not isinstance(delay_steps, (int, np.integer)):
        raise ConfigError(f"{key}: delay must be an integer number of steps, got {delay_steps!r}")
    indices = np.asarray(indices, dtype=np.int64)
    d = int(delay_steps)
    if d >= 0:
        return np.concatenate([np.full(d, indices[0], dtype=np.int64), indices])
    if len(indices) + d < MIN_STEPS:
        raise ConfigError(
            f"{key}: delay {d} trims {-d} steps from a sequence of {len(indices)}; "
            f"at least {MIN_STEPS} must remain (use a delay >= {MIN_STEPS - len(indices)})"
        )
    return indices[-d:]


#: ``augment.joint_timing`` values: the measured joints of the kept step (the paper), or those one
#: source step after the previous kept step (where the arm reads them when the sequence is run).
JOINT_TIMINGS = ("kept_step", "after_previous_command")


def joint_steps(steps: np.ndarray, timing: str = "kept_step", mask: np.ndarray | None = None,
                key: str = "augment.joint_timing") -> np.ndarray:
    """The source steps whose measured joints go with output steps ``steps`` (int64 [length]).

    ``kept_step``: ``steps`` themselves. ``after_previous_command``: ``min(steps[t-1] + 1, steps[t])``
    from t = 1 (step 0 and a delay's copies of the first step keep their own); the end padding
    (``mask`` False) repeats the last real step's, as the dataset's other keys do.
    """
    if timing not in JOINT_TIMINGS:
        raise ConfigError(f"{key}: {timing!r} (allowed: {', '.join(JOINT_TIMINGS)})")
    steps = np.asarray(steps, dtype=np.int64)
    if timing == "kept_step" or len(steps) < 2:
        return steps
    out = np.concatenate([steps[:1], np.minimum(steps[:-1] + 1, steps[1:])])
    if mask is not None and not np.all(mask):
        real = np.nonzero(mask)[0]
        out[real[-1] + 1:] = out[real[-1]]
    return out


def augment_indices(n_steps: int, speed_ratio: float, delay_steps: int) -> np.ndarray:
    """Speed change, then phase shift (the delay counts steps of the sped-up sequence)."""
    return phase_indices(speed_indices(n_steps, speed_ratio), delay_steps)


def change_indices(
    n_steps: int, ratio_from: float, ratio_to: float, change_step: int, key: str = "speed_changes"
) -> tuple[np.ndarray, int]:
    """Source steps of a sequence whose rate switches from ``ratio_from`` to ``ratio_to`` at source step ``change_step``.

    Returns ``(indices, k)``: int64 source steps (while ``< n_steps``) and the first output
    step played at ``ratio_to``. Positions are exact fractions, so a change from 1 to 2 at
    ``c`` plays ``..., c - 1, c, c + 2, c + 4, ...``.
    """
    r1, r2 = exact_ratio(ratio_from, key), exact_ratio(ratio_to, key)
    n_steps, change_step = int(n_steps), int(change_step)
    position, out, switch = Fraction(0), [], None
    while position < n_steps:
        out.append(int(position))  # floor of a non-negative fraction
        if position >= change_step and switch is None:
            switch = len(out) - 1
        position += r1 if switch is None else r2
    if switch is None:
        switch = len(out)
    if len(out) < MIN_STEPS:
        raise ConfigError(f"{key}: the change {float(r1):g} -> {float(r2):g} leaves {len(out)} of {n_steps} steps")
    return np.asarray(out, dtype=np.int64), switch


def change_step(grasp_step: int, ratio_from: float, lead_s: float, fps: float) -> int:
    """Source step of a change ``lead_s`` seconds of belt time before the grasp at ``grasp_step`` (at least 1)."""
    return max(int(round(grasp_step - float(ratio_from) * float(lead_s) * float(fps))), 1)


def grasp_step(gripper_commands: np.ndarray) -> int:
    """First step whose gripper command lies past the middle of the log's open-to-closed range (0 if it never closes)."""
    g = np.asarray(gripper_commands, dtype=np.float64)
    middle = 0.5 * (float(g[0]) + float(g.min()))
    closing = np.nonzero(g < middle)[0]
    return int(closing[0]) if len(closing) and g.min() < g[0] else 0


def pad_to_length(
    indices: np.ndarray, length: int, max_crop: int = 0, key: str = "length"
) -> tuple[np.ndarray, np.ndarray, int]:
    """Bring ``indices`` to ``length`` by repeating the last one; return ``(indices, mask, cropped)``.

    ``mask`` (bool ``[length]``) is True on real steps, False on the end padding. A
    sequence longer than ``length`` loses its last steps when at most ``max_crop`` are
    over (``cropped`` says how many); otherwise :class:`ConfigError` naming ``key``.
    """
    indices = np.asarray(indices, dtype=np.int64)
    length = int(length)
    over = len(indices) - length
    if over > max_crop:
        raise ConfigError(
            f"{key}: target length {length} is shorter than a sequence of {len(indices)} steps; "
            f"use a length >= {len(indices) - max_crop}"
        )
    cropped = max(over, 0)
    real = indices[: len(indices) - cropped]
    out = np.empty(length, dtype=np.int64)
    out[: len(real)] = real
    out[len(real) :] = real[-1]
    mask = np.zeros(length, dtype=bool)
    mask[: len(real)] = True
    return out, mask, cropped


@dataclass(frozen=True)
class GridEntry:
    """One augmented sequence: which source, how, and the source steps it plays."""

    source: int  # index into the list of sources
    speed_ratio: float
    delay_steps: int
    steps: np.ndarray  # int64 [length] source step played at each output step
    mask: np.ndarray  # bool [length] True on real steps
    cropped_steps: int  # steps a delay pushed past the length and that were dropped
    speed_ratio_to: float | None = None  # speed changes only: the ratio after the change
    change_output_step: int | None = None  # speed changes only: first output step at speed_ratio_to (delay included)


def check_grid(values: Sequence, key: str, kind: str) -> list:
    """A non-empty list of distinct values; :class:`ConfigError` naming ``key`` otherwise."""
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence):
        raise ConfigError(f"{key}: must be a list of {kind}, got {values!r}")
    values = list(values)
    if not values:
        raise ConfigError(f"{key}: must list at least one {kind[:-1]}, got an empty list")
    seen: dict = {}
    for value in values:
        canon = exact_ratio(value, key) if kind == "speed ratios" else value
        if canon in seen:
            raise ConfigError(f"{key}: duplicate entry {value!r} (entries must be distinct, got {values})")
        seen[canon] = value
    return values


def check_spec(speed_ratios: Sequence[float], delay_steps: Sequence[int], key: str) -> tuple[list, list]:
    """Validate a grid's ratios (distinct, >= 1) and delays (distinct integers); errors name ``key``."""
    ratios = check_grid(speed_ratios, f"{key}.speed_ratios", "speed ratios")
    for d in delay_steps if isinstance(delay_steps, Sequence) and not isinstance(delay_steps, str) else ():
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)):
            raise ConfigError(f"{key}.delay_steps: delays must be integers (steps), got {d!r}")
    delays = check_grid(delay_steps, f"{key}.delay_steps", "delays")
    return ratios, delays


def check_changes(
    speed_changes: Sequence, change_leads_s: Sequence, key: str
) -> tuple[list[tuple[float, float]], list[float]]:
    """Validate speed changes (pairs of distinct ratios >= 1) and their leads (distinct seconds > 0)."""
    if isinstance(speed_changes, (str, bytes)) or not isinstance(speed_changes, Sequence):
        raise ConfigError(f"{key}.speed_changes: must be a list of [ratio_from, ratio_to] pairs, got {speed_changes!r}")
    changes = []
    for pair in speed_changes:
        if isinstance(pair, (str, bytes)) or not isinstance(pair, Sequence) or len(pair) != 2:
            raise ConfigError(f"{key}.speed_changes: each entry must be a pair [ratio_from, ratio_to], got {pair!r}")
        r1, r2 = (exact_ratio(r, f"{key}.speed_changes") for r in pair)
        if r1 == r2:
            raise ConfigError(f"{key}.speed_changes: {list(pair)} does not change the speed (use speed_ratios)")
        if (r1, r2) in [(exact_ratio(a), exact_ratio(b)) for a, b in changes]:
            raise ConfigError(f"{key}.speed_changes: duplicate entry {list(pair)}")
        changes.append((float(pair[0]), float(pair[1])))
    if not changes:
        return [], []
    leads = check_grid(change_leads_s, f"{key}.change_leads_s", "leads")
    for lead in leads:
        if isinstance(lead, bool) or not isinstance(lead, (int, float)) or not math.isfinite(lead) or lead <= 0:
            raise ConfigError(f"{key}.change_leads_s: leads must be seconds > 0, got {lead!r}")
    return changes, [float(lead) for lead in leads]


def augmentation_grid(
    source_lengths: Sequence[int],
    speed_ratios: Sequence[float],
    delay_steps: Sequence[int],
    length: int | None = None,
    crop_delayed_tail: bool = True,
    key: str = "augment",
    length_key: str = "augment.length",
    speed_changes: Sequence = (),
    change_leads_s: Sequence[float] = (),
    grasp_steps: Sequence[int] | None = None,
    fps: float = 10.0,
) -> list[GridEntry]:
    """The Cartesian product sources × ``speed_ratios`` × ``delay_steps`` (paper III-A, IV-B).

    ``length`` defaults to the longest source. Entries come in nesting order: source
    major, then ratio, then delay. ``key`` prefixes the config keys named in errors
    (``<key>.speed_ratios``, ``<key>.delay_steps``); ``length_key`` names the length.
    With ``speed_changes``, each source's fixed-ratio entries are followed by its changes ×
    ``change_leads_s`` × delays, placed before each source's grasp step (``grasp_steps``).
    """
    lengths = [int(n) for n in source_lengths]
    if not lengths:
        raise ConfigError(f"{key}: the source set is empty; at least one episode is needed")
    ratios, delays = check_spec(speed_ratios, delay_steps, key)
    if length is None:
        length = max(lengths)
    if isinstance(length, bool) or not isinstance(length, (int, np.integer)) or length < MIN_STEPS:
        raise ConfigError(f"{length_key}: must be an integer >= {MIN_STEPS} or null, got {length!r}")
    changes, leads = check_changes(speed_changes, change_leads_s, key)
    if changes and (grasp_steps is None or len(grasp_steps) != len(lengths)):
        raise ConfigError(f"{key}.speed_changes: every source needs its grasp step")

    def entry(s: int, indices: np.ndarray, r: float, d: int, what: str, **change) -> GridEntry:
        shifted = phase_indices(indices, d, key=f"{key}.delay_steps")
        max_crop = max(int(d), 0) if crop_delayed_tail else 0
        try:
            steps, mask, cropped = pad_to_length(shifted, length, max_crop=max_crop, key=length_key)
        except ConfigError as exc:
            raise ConfigError(f"{exc} (sequence: source {s}, {what}, delay {d})") from None
        return GridEntry(s, float(r), int(d), steps, mask, cropped, **change)

    entries = []
    for s, n in enumerate(lengths):
        for r in ratios:
            fast = speed_indices(n, r, key=f"{key}.speed_ratios")
            entries.extend(entry(s, fast, r, d, f"speed ratio {r}") for d in delays)
        for r1, r2 in changes:
            for lead in leads:
                c = change_step(grasp_steps[s], r1, lead, fps)
                indices, k = change_indices(n, r1, r2, c, key=f"{key}.speed_changes")
                entries.extend(entry(s, indices, r1, d, f"speed change {r1:g} -> {r2:g} {lead:g} s before the grasp",
                                     speed_ratio_to=float(r2), change_output_step=max(int(k) + int(d), 0))
                               for d in delays)
    return entries


@dataclass(frozen=True)
class DatasetSpec:
    """One dataset to build (``conf/augment/default.yaml``, e.g. ``augment.proposed``).

    ``source`` names a folder of raw logs under :attr:`AugmentConfig.input_dir` (a teach
    set: ``slow`` or ``manual``). The default grid (ratio 1, delay 0) copies the logs
    unchanged, which is the ``conventional`` dataset.
    """

    source: str
    speed_ratios: tuple[float, ...] = (1.0,)
    delay_steps: tuple[int, ...] = (0,)
    speed_changes: tuple[tuple[float, float], ...] = ()  # [ratio_from, ratio_to] pairs; () = none (the paper)
    change_leads_s: tuple[float, ...] = (0.5, 1.0, 1.5)  # belt seconds before the grasp at which a change happens


#: The paper's speed-ratio grid (IV-B): 50 rpm demonstrations made 1, 1.5 and 2 times faster (50, 75, 100 rpm).
SPEED_RATIOS: tuple[float, ...] = (1.0, 1.5, 2.0)

#: The datasets the stage builds, in this order (paper IV-B).
DATASET_NAMES = ("proposed", "conventional", "test")


@dataclass(frozen=True)
class AugmentConfig:
    """The ``augment`` config group (paper IV-B values are the defaults in ``conf/augment/default.yaml``)."""

    proposed: DatasetSpec = DatasetSpec("slow", SPEED_RATIOS, (0, 10, 20))
    conventional: DatasetSpec = DatasetSpec("manual")
    test: DatasetSpec = DatasetSpec("slow", (1.25, 1.75), (5, 15))
    length: int | None = 140  # steps per sequence; null = longest source
    crop_delayed_tail: bool = True  # a delay shifts inside the window: drop steps it pushes past `length`
    joint_timing: str = "kept_step"  # kept_step (the paper) | after_previous_command (JOINT_TIMINGS)
    fps: float = 10.0  # control rate of the sources and of the output time grid [Hz]
    input_dir: str = "data/raw"  # raw logs, one folder per teach set
    output_dir: str = "data/datasets"  # <name>.npz per dataset + summary.json
    figure: str | None = "reports/figures/augmentation.png"  # Fig. 2; null skips it
    figure_joint: int = 1  # joint drawn in the figure (0-based; 1 = j2, the shoulder)

    def datasets(self) -> dict[str, DatasetSpec]:
        return {name: getattr(self, name) for name in DATASET_NAMES}


def augment_config_from_dict(values: dict) -> AugmentConfig:
    """Build :class:`AugmentConfig` from the plain ``augment`` mapping; unknown keys are errors."""
    return config_from_mapping(AugmentConfig, values, "augment")
