"""The evaluation grid: tasks, belt conditions, lanes, objects and seeded trials.

Implements the protocol of paper section V:

* ``table1`` (V-A, Table I): the belt conditions ``fixed-50``, ``fixed-68``, ``fixed-75``,
  ``fixed-88``, ``fixed-100`` (68 and 88 rpm untaught), ``step-50-100``, ``step-100-50``
  and ``random`` at lanes A-E (taught A, C, E; untaught B, D). The paper ran 10 trials per
  cell; the default here is 20.
* ``disturbance`` (V-C): the object is pushed to another lane just before it reaches the
  robot, or taken off the belt and put back upstream; the episode is longer, success is a
  grasp before it ends.
* ``untaught-objects`` (V-D): other objects at the untaught 88 rpm.
* ``rolling-ball`` (V-E): a ball rolled across the belt that bounces off the wall.
* ``irregular`` (V-F, first limitation): the apple's wobbling path.
* ``generalisation`` (beyond the paper): fixed speeds 30-150 rpm x 9 positions in metres from lane A
  to lane E, where success falls off between and past the taught conditions; run for the ``lstm``
  runs only (``models: [lstm]``) and, by the ``ceiling`` stage, for the ideal controller.

Off the paper's grid, a task may list any belt speed within ``world.rpm_limits`` (the twin's
extrapolation range, which contains the paper's ``world.rpm_range``)
(``fixed-65``, ``step-50-67.5``: :func:`movgrasp.vocabulary.condition_rpms`) and any start
position across the belt between the outer lanes, as a number in metres beside the lane letters
(``lanes: [A, C, 0.158]``); such a position is taught when it lies within
:data:`movgrasp.vocabulary.TAUGHT_TOLERANCE_M` of a taught lane's centre line.

Every trial gets a seed from a stable integer scheme (:func:`trial_seed`) in the
evaluation range (``seed_base`` = 100000 by default), apart from the teaching seeds
(0 upward), so no trial repeats a demonstration. Seeds never come from Python's
``hash()``, which changes from process to process.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Iterable, Mapping, Sequence

from movgrasp.configs import config_from_mapping
from movgrasp.errors import ConfigError
from movgrasp.vocabulary import (
    CONDITIONS, LANES, POSITION_DECIMALS, TASKS, TAUGHT_LANES, condition_rpms, position_label, positions_of,
)

#: Disturbance and motion events a trial can carry ("none": the object just rides the belt).
EVENTS: tuple[str, ...] = ("none", "lane_push", "take_off_put_back", "roll")

#: Radices of the seed scheme (see :func:`trial_seed`).
MAX_TRIALS_PER_CELL = 1000
MAX_OBJECTS = 20
#: Seeds of the paper's grid (Table I conditions at lanes A-E) use indices below this; the others above.
_PAPER_INDICES = 10 * 10 * 10 * MAX_OBJECTS
#: Position codes: lane letters 0-9, a position in metres 10 + its tenths of a millimetre (below 1 m).
_POSITION_CODES = 10 + 10**4


def _condition_code(condition: str) -> int:
    # Injective over condition names: Table I's index (0-9), fixed 10 + tenths of rpm, step after those.
    if condition in CONDITIONS:
        return CONDITIONS.index(condition)
    kind, rpms = condition_rpms(condition)
    tenths = [round(rpm * 10) for rpm in rpms]
    return 10 + tenths[0] if kind == "fixed" else 10 + 10**4 + tenths[0] * 10**4 + tenths[1]


def _position_code(lane: str) -> int:
    # Injective over lane labels: the letter's index (0-9), a position 10 + tenths of a millimetre.
    return LANES.index(lane) if lane in LANES else 10 + round(float(lane) * 10**POSITION_DECIMALS)


def trial_seed(seed_base: int, task: str, condition: str, lane: str, object_index: int, trial: int) -> int:
    """The seed of one trial: a mixed-radix integer, the same in every process and run.

    On the paper's grid (a Table I condition at a lane letter)
    ``seed_base + trial + 1000 * (object + 20 * (lane + 10 * (condition + 10 * task)))``
    with each name's index in :mod:`movgrasp.vocabulary`'s ``TASKS``, ``CONDITIONS``, ``LANES`` and the
    object's index in the configured object catalogue. Off it (any other speed or a position in
    metres) the index is ``20000 + object + 20 * (task + 10 * (position + 10010 * condition))``
    with injective codes of the condition (Table I's index, else from its speeds in tenths of
    rpm) and the position (the letter's index, else 10 + its tenths of a millimetre): above
    every paper index, so no two trials share a seed. Selecting a subset of the grid
    therefore never changes the seed of a trial that stays in it.
    """
    if not 0 <= trial < MAX_TRIALS_PER_CELL:
        raise ConfigError(f"eval: trial index {trial} out of range (at most {MAX_TRIALS_PER_CELL} trials per cell)")
    if not 0 <= object_index < MAX_OBJECTS:
        raise ConfigError(f"eval.objects: at most {MAX_OBJECTS} objects are supported, got index {object_index}")
    if condition in CONDITIONS and lane in LANES:
        index = TASKS.index(task) * 10 + CONDITIONS.index(condition)
        index = index * 10 + LANES.index(lane)
        index = index * MAX_OBJECTS + object_index
    else:
        index = _condition_code(condition) * _POSITION_CODES + _position_code(lane)
        index = _PAPER_INDICES + object_index + MAX_OBJECTS * (TASKS.index(task) + 10 * index)
    return int(seed_base) + trial + MAX_TRIALS_PER_CELL * index


@dataclass(frozen=True)
class TaskSpec:
    """One evaluation task: the product of its conditions, lanes and objects, ``trials`` each.

    ``events`` are cycled over the trials of a cell (trial ``i`` carries
    ``events[i % len(events)]``), so trial numbers stay unique within a cell.
    """

    name: str
    conditions: tuple[str, ...]
    lanes: tuple[str, ...]
    objects: tuple[str, ...]
    events: tuple[str, ...] = ("none",)
    trials: int = 20
    episode_steps: int = 140
    #: Model kinds (``models.<kind>``) whose runs evaluate this task; None: every run.
    models: tuple[str, ...] | None = None


@dataclass(frozen=True)
class TrialSpec:
    """One closed-loop trial: everything the world needs to reset, plus its identity."""

    task: str
    condition: str
    lane: str
    object: str
    trial: int
    trial_seed: int
    event: str
    episode_steps: int
    positions: str

    @property
    def key(self) -> tuple[str, str, str, str, int]:
        return (self.task, self.condition, self.lane, self.object, self.trial)

    def to_dict(self) -> dict[str, Any]:
        return {
            "task": self.task, "condition": self.condition, "lane": self.lane, "object": self.object,
            "trial": self.trial, "trial_seed": self.trial_seed, "event": self.event,
            "episode_steps": self.episode_steps, "positions": self.positions,
        }


@dataclass(frozen=True)
class GridConfig:
    """Which tasks to run and how each is built (``conf/eval/default.yaml``: ``run_tasks``, ``tasks``)."""

    tasks: Mapping[str, TaskSpec]
    run_tasks: tuple[str, ...] = ("table1",)
    seed_base: int = 100000
    #: The object catalogue whose order fixes the seed scheme's object index.
    objects: tuple[str, ...] = ("red_cylinder",)
    taught_lanes: tuple[str, ...] = TAUGHT_LANES
    #: Centre lines [m] of the taught lanes (from ``world.lanes``): which positions in metres are taught.
    taught_y: tuple[float, ...] = ()


@dataclass(frozen=True)
class TaskSettings:
    """One ``eval.tasks.<name>`` mapping as ``conf/eval/default.yaml`` writes it (types only;
    :func:`parse_task` checks its names and ranges and builds the :class:`TaskSpec`)."""

    conditions: tuple[str, ...]
    #: Lane letters and positions in metres, or a span ``{from: A, to: E, count: 9}``: checked by
    #: :func:`_lanes`, as a list or a mapping whose key ``from`` is no dataclass field name.
    lanes: Any
    objects: tuple[str, ...]
    trials: int
    events: tuple[str, ...] = ("none",)
    episode_steps: int = 140
    models: tuple[str, ...] | None = None


@dataclass(frozen=True)
class GridSettings:
    """The grid's keys of the ``eval`` mapping as ``conf/eval/default.yaml`` writes them (types only;
    :func:`parse_grid` checks their names and ranges and builds the :class:`GridConfig`)."""

    seed_base: int = 100000
    run_tasks: tuple[str, ...] = ("table1",)
    objects: tuple[str, ...] = ("red_cylinder",)
    taught_lanes: tuple[str, ...] = TAUGHT_LANES
    #: Task name -> its :class:`TaskSettings` mapping, typed by :func:`parse_task` once the name is
    #: checked (an unknown task is named as such, not by the keys its settings lack).
    tasks: dict[str, Any] = field(default_factory=dict)


def _names(names: Sequence[str], key: str) -> tuple[str, ...]:
    # A list of names (its type checked by config_from_mapping): at least one, none twice.
    names = tuple(names)
    if not names:
        raise ConfigError(f"{key}: the list is empty; give at least one name")
    if len(set(names)) != len(names):
        raise ConfigError(f"{key}: names listed twice in {list(names)}")
    return names


def _check_allowed(names: Iterable[str], allowed: Sequence[str], key: str) -> None:
    for name in names:
        if name not in allowed:
            raise ConfigError(f"{key}: unknown name {name!r} (allowed: {', '.join(allowed)})")


def _conditions(value: Sequence[str], rpm_limits: Sequence[float], key: str) -> tuple[str, ...]:
    conditions = _names(value, key)
    low, high = (float(v) for v in rpm_limits)
    for name in conditions:
        parsed = condition_rpms(name)
        if parsed is None:
            raise ConfigError(
                f"{key}: unknown name {name!r} (allowed: random, fixed-<rpm>, step-<rpm>-<rpm>, e.g. fixed-65, step-50-67.5)"
            )
        if any(not low <= rpm <= high for rpm in parsed[1]):
            raise ConfigError(f"{key}: {name} is outside world.rpm_limits [{low:g}, {high:g}] (the twin's belt speeds)")
    return conditions


def _span(value: Mapping[str, Any], lanes_y: Mapping[str, float], key: str) -> list[float]:
    # {from: A, to: E, count: 9}: count positions evenly from one lane's centre line to another's, in metres.
    if set(value) != {"from", "to", "count"}:
        raise ConfigError(f"{key}: a span of positions needs exactly the keys count, from, to (e.g. {{from: A, to: E, count: 9}}), "
                          f"got {sorted(value)}")
    _check_allowed([value["from"], value["to"]], LANES, key)
    count = _positive_int(value["count"], f"{key}.count", minimum=2)
    a, b = float(lanes_y[value["from"]]), float(lanes_y[value["to"]])
    return [round(a + (b - a) * i / (count - 1), POSITION_DECIMALS) for i in range(count)]


def _lanes(value: Any, lanes_y: Mapping[str, float], key: str) -> tuple[str, ...]:
    # Lane letters as they are; a number is a start position in metres, between the outer lanes;
    # a mapping {from, to, count} is that many positions evenly between two lanes (world.lanes).
    if isinstance(value, Mapping):
        value = _span(value, lanes_y, key)
    if isinstance(value, str) or not isinstance(value, Iterable):
        raise ConfigError(f"{key}: expected a list of lane letters or positions in metres, got {value!r}")
    low, high = min(lanes_y.values()), max(lanes_y.values())
    labels = []
    for entry in value:
        if isinstance(entry, bool) or not isinstance(entry, (str, int, float)):
            raise ConfigError(f"{key}: expected a lane letter or a position in metres, got {entry!r}")
        if isinstance(entry, str):
            _check_allowed([entry], LANES, key)
            labels.append(entry)
            continue
        if not low <= entry <= high:
            raise ConfigError(f"{key}: {entry!r} m is outside the lanes' span world.lanes [{low:g}, {high:g}] m")
        if abs(entry * 10**POSITION_DECIMALS - round(entry * 10**POSITION_DECIMALS)) > 1e-6:
            raise ConfigError(f"{key}: {entry!r} m: give a position to {POSITION_DECIMALS} decimals (0.1 mm) at most")
        labels.append(position_label(entry))
    return _names(labels, key)


def _positive_int(value: Any, key: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{key}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def parse_task(
    name: str,
    raw: Mapping[str, Any] | TaskSettings,
    objects: Sequence[str],
    *,
    lanes_y: Mapping[str, float],
    rpm_limits: Sequence[float],
    prefix: str = "eval.tasks",
) -> TaskSpec:
    """Build a :class:`TaskSpec` from its config mapping (:class:`TaskSettings`); every name is checked.

    ``lanes`` is a list of lane letters and positions in metres, or ``{from: A, to: E, count: 9}``:
    ``count`` positions evenly from one lane's centre line to another's (to 0.1 mm).

    ``lanes_y`` (``world.lanes``) bounds the positions in metres, ``rpm_limits`` (``world.rpm_limits``)
    the speeds of the conditions. ``models`` (optional) lists the model kinds whose runs evaluate
    the task (:func:`for_model`).
    """
    key = f"{prefix}.{name}"
    if name not in TASKS:
        raise ConfigError(f"{key}: unknown task {name!r} (allowed: {', '.join(TASKS)})")
    s = config_from_mapping(TaskSettings, raw, key)
    conditions = _conditions(s.conditions, rpm_limits, f"{key}.conditions")
    lanes = _lanes(s.lanes, lanes_y, f"{key}.lanes")
    task_objects = _names(s.objects, f"{key}.objects")
    _check_allowed(task_objects, objects, f"{key}.objects")
    events = _names(s.events, f"{key}.events")
    _check_allowed(events, EVENTS, f"{key}.events")
    trials = _positive_int(s.trials, f"{key}.trials")
    if trials > MAX_TRIALS_PER_CELL:
        raise ConfigError(f"{key}.trials: at most {MAX_TRIALS_PER_CELL} trials per cell, got {trials}")
    steps = _positive_int(s.episode_steps, f"{key}.episode_steps", minimum=2)
    models = None if s.models is None else _names(s.models, f"{key}.models")
    return TaskSpec(name, conditions, lanes, task_objects, events, trials, steps, models)


def parse_grid(
    tasks: Mapping[str, Mapping[str, Any] | TaskSettings],
    run_tasks: Sequence[str],
    objects: Sequence[str],
    seed_base: int = 100000,
    taught_lanes: Sequence[str] = TAUGHT_LANES,
    *,
    lanes_y: Mapping[str, float],
    rpm_limits: Sequence[float],
) -> GridConfig:
    """Parse ``eval.tasks`` / ``eval.run_tasks`` / ``eval.objects`` into a :class:`GridConfig`.

    The values' types are checked as :class:`GridSettings` (values already typed, e.g. those of an
    ``EvalSettings``, pass unchanged); each task's as :class:`TaskSettings` by :func:`parse_task`.
    ``lanes_y`` and ``rpm_limits`` are the world's (``world.lanes``, ``world.rpm_limits``): they bound
    the speeds and positions a task may list and place the taught lanes.
    """
    given = {"seed_base": seed_base, "run_tasks": run_tasks, "objects": objects, "taught_lanes": taught_lanes, "tasks": tasks}
    s = config_from_mapping(GridSettings, given, "eval")
    catalogue = _names(s.objects, "eval.objects")
    if len(catalogue) > MAX_OBJECTS:
        raise ConfigError(f"eval.objects: at most {MAX_OBJECTS} objects, got {len(catalogue)}")
    selected = _names(s.run_tasks, "eval.run_tasks")
    _check_allowed(selected, TASKS, "eval.run_tasks")
    for name in selected:
        if name not in s.tasks:
            raise ConfigError(f"eval.run_tasks: task {name!r} has no settings under eval.tasks")
    parsed = {name: parse_task(name, raw, catalogue, lanes_y=lanes_y, rpm_limits=rpm_limits) for name, raw in s.tasks.items()}
    if s.seed_base < 100000:
        raise ConfigError(
            f"eval.seed_base: expected an integer >= 100000 (evaluation seeds stay apart from teaching seeds), got {s.seed_base!r}"
        )
    taught = _names(s.taught_lanes, "eval.taught_lanes")
    _check_allowed(taught, LANES, "eval.taught_lanes")
    return GridConfig(parsed, selected, s.seed_base, catalogue, taught, tuple(float(lanes_y[lane]) for lane in taught))


def for_model(grid: GridConfig, model: str, known_models: Sequence[str] | None = None) -> GridConfig:
    """The grid a run of model kind ``model`` evaluates: ``run_tasks`` without the tasks whose
    ``models`` list leaves it out (e.g. ``generalisation`` runs for ``lstm`` runs only).

    ``known_models`` (the ``models`` catalogue's kinds), when given, checks every task's list.
    The seeds of the tasks kept do not change (:func:`trial_seed` holds no other task).
    """
    if known_models is not None:
        for name, spec in grid.tasks.items():
            if spec.models is not None:
                _check_allowed(spec.models, tuple(known_models), f"eval.tasks.{name}.models")
    kept = tuple(t for t in grid.run_tasks if grid.tasks[t].models is None or model in grid.tasks[t].models)
    return replace(grid, run_tasks=kept)


def build_trials(grid: GridConfig) -> list[TrialSpec]:
    """Every trial of the selected tasks, in a fixed order (task, condition, lane, object, trial)."""
    trials: list[TrialSpec] = []
    for name in TASKS:
        if name not in grid.run_tasks:
            continue
        spec = grid.tasks[name]
        for condition in spec.conditions:
            for lane in spec.lanes:
                for obj in spec.objects:
                    object_index = grid.objects.index(obj)
                    for i in range(spec.trials):
                        trials.append(
                            TrialSpec(
                                task=name,
                                condition=condition,
                                lane=lane,
                                object=obj,
                                trial=i,
                                trial_seed=trial_seed(grid.seed_base, name, condition, lane, object_index, i),
                                event=spec.events[i % len(spec.events)],
                                episode_steps=spec.episode_steps,
                                positions=positions_of(lane, grid.taught_lanes, grid.taught_y),
                            )
                        )
    if not trials:
        raise ConfigError("eval: the selected tasks hold zero trials")
    return trials


__all__ = [
    "EVENTS", "GridConfig", "GridSettings", "TaskSettings", "TaskSpec", "TrialSpec",
    "build_trials", "for_model", "parse_grid", "parse_task", "trial_seed",
]
