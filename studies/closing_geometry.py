"""Where the object is when the gripper closes: the closing geometry of Table I trials (a diagnostic).

The failure labels say *that* a trial was knocked or late; this study measures *how far off*
the hand was. Each policy runs chosen Table I cells with Table I's own trial seeds (so its
successes match the ``evaluate`` stage's for the same checkpoint), and for every trial the
step that :func:`movgrasp.rollout.labels.label_trial` judges (the closing nearest to the
object) gives the object's offset from the fingertips' centre: along the belt (positive: the
object has passed), across it (positive: beyond the hand, away from the robot) and vertically
(positive: the object's origin above the fingertips). Under a speed change it also gives the
time from the change to the closing, and the offset a policy that ignored the change would
have had: the extra belt travel, (v_after - v_before) x that time. The ideal controller
(``ideal``) is the reference of what a grasp that works looks like::

    python studies/closing_geometry.py --params params.yaml \
        --policy s0=<repro>/models/proposed-lstm-s0/validated.ckpt --policy ideal=ideal \
        --conditions fixed-50 fixed-100 step-50-100 step-100-50 --trials 10 --out closing

writes ``<out>/closing.csv`` (one row per trial), ``<out>/closing.md`` (per policy and
condition: successes, and the median offsets of successes and failures) and
``<out>/closing.png`` (offsets at closing per condition; under speed changes, the offset
against the time since the change beside the no-adaptation line). Each row also gives how the
trial ends (the object's height, whether it lies between the fingers, how many trailing steps
the arm stood still), and the summary counts the failures that *stalled*: a grasp made, then
neither lifted to the success height nor let go, the arm standing still for the last 3 s or more.

A source ``gripper-oracle:<checkpoint>`` splits the blame between the arm and the gripper: the
checkpoint's policy moves the arm, and an oracle that reads the simulator's state closes the
gripper, once and for good, at the first step at which the object lies between the open fingers and
its along-belt offset from the fingertips, extrapolated one control step ahead, is within
``ORACLE_ALONG_M`` or changes sign (the object will pass the fingers' centre within the step).
Until then the gripper is held open. The policy is fed the gripper it then measures, so its own
state goes on from the oracle's closing. What this policy grasps is what the learned arm path
allows a perfectly timed gripper; the rest of the gap is the arm's::

    python studies/closing_geometry.py --params params.yaml --policy s0=<ckpt> --policy s0-oracle=gripper-oracle:<ckpt> \
        --conditions fixed-50 fixed-68 fixed-75 fixed-88 fixed-100 step-50-100 step-100-50 random --trials 10 --out oracle

``--dataset <repro>/data/datasets/proposed.npz`` adds the same question without the twin: on
each training sequence, how far (at the tool point, forward kinematics) the policy's command
is from the sequence's own command, over the sequence and over the steps just before the
sequence closes the gripper; fed the sequence's measured joints (``teacher``, as in training)
or its own previous command (``free``), with the sequence's frames either way. Two references
put the errors on a scale: ``hold``, a command equal to the measured joints it is given (a
policy that knows nothing of the motion), and ``previous command``, the sequence's own command
one step late. Each row also gives how many steps after the sequence's closing the policy's
gripper closes, as sent (``close_offset_steps``) and, fed the measured joints, where its
predicted gripper first passes the middle of the open -> closed range
(``mid_close_offset_steps``; the hysteresis sends it closed only past ``close_above``). Rows go
to ``<out>/fit.csv``, medians per lane and speed ratio to ``<out>/fit.md``, and per policy
and input with the closing offsets to ``<out>/fit_summary.md``. ``--fit-epochs
<models>/<run> ...`` runs that fit for every saved epoch of each run (``epochs/``, and ``best``),
without the twin: ``<out>/fit_epochs.csv`` and ``<out>/fit_epochs.png`` (the error near the
closing beside the error over the whole sequence, per saved epoch)::

    python studies/closing_geometry.py --dataset <repro>/data/datasets/proposed.npz \
        --fit-epochs <repro>/models/proposed-lstm-s{0,1,2} --out closing
"""

from __future__ import annotations

import argparse
import functools
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd
import yaml

from movgrasp.data.dataset import SequenceDataset, load_dataset
from movgrasp.rollout.backends import make_sim_env, sim_arm_facts, sim_reset_options
from movgrasp.rollout.eval_config import eval_config_from_mapping
from movgrasp.rollout.grid import build_trials
from movgrasp.rollout.labels import LabelConfig, label_trial
from movgrasp.rollout.loop import TrialLog
from movgrasp.rollout.policy_sources import IdealPolicy, load_policy
from movgrasp.rollout.summaries import ArmFacts
from movgrasp.rollout.vector import TrialJob, VectorConfig, make_batches, run_batches
from movgrasp.world import WorldConfig
from movgrasp.robot.kinematics import forward

COLUMNS = (
    "policy", "condition", "lane", "trial", "trial_seed", "success", "failure", "close_step", "close_time_s",
    "along_mm", "across_mm", "vertical_mm", "gap_mm", "rpm_at_close", "change_time_s", "since_change_s",
    "ignored_change_mm", "leave_step", "end_height_mm", "end_between", "still_steps",
)

#: A command entry j1..j4 that changes less than this [rad] from one step to the next counts as still.
STILL_RAD = 0.01
#: A failed trial *stalled* when it ends with the object between the fingers and the arm still for
#: at least this many steps (3 s): a grasp that was made, then neither lifted nor let go.
STALL_STEPS = 30


def closing_geometry(log: TrialLog, arm: ArmFacts, labels: LabelConfig, speed_per_rpm: float) -> dict[str, Any]:
    """One trial's label and the object's offset from the fingertips at the judged closing.

    Offsets are in millimetres in the belt's frame: ``along`` the direction of travel,
    ``across`` it (horizontal, positive to the left of travel: away from the robot, whose
    base lies on the right of the belt), ``vertical``. ``change_time_s`` is the first step
    whose belt speed differs from the first step's (None on a constant belt),
    ``ignored_change_mm`` the extra travel since then at the speed difference
    (``speed_per_rpm``: belt metres per second per rpm, the world's ``belt_speed(1)``).
    """
    info = log.info
    outcome = label_trial(info | {"commands": log.commands}, log.success, arm.gripper_open, arm.gripper_closed,
                          arm.belt_direction, labels, log.nan_action)
    row: dict[str, Any] = {"success": int(outcome.success), "failure": outcome.failure}
    n = log.steps
    rpm = np.asarray(info["belt_rpm"], dtype=np.float64) if n else np.zeros(0)
    times = np.asarray(info["time"], dtype=np.float64) if n else np.zeros(0)
    changed = np.flatnonzero(np.abs(rpm - rpm[0]) > 1e-9) if n else np.zeros(0, int)
    change = int(changed[0]) if changed.size else None
    row["change_time_s"] = float(times[change]) if change is not None else None
    deviation = np.abs(log.joints[:, :4] - log.joints[0, :4]).max(axis=1) if n else np.zeros(0)
    left = np.flatnonzero(deviation > labels.leave_distance)
    row["leave_step"] = int(left[0]) if left.size else None
    row.update(end_state(log))
    close = outcome.close_step
    row["close_step"] = close
    if close is None:
        row.update(close_time_s=None, along_mm=None, across_mm=None, vertical_mm=None, gap_mm=None,
                   rpm_at_close=None, since_change_s=None, ignored_change_mm=None)
        return row
    direction = np.asarray(arm.belt_direction, dtype=np.float64)
    direction = direction / np.linalg.norm(direction)
    across_dir = np.cross([0.0, 0.0, 1.0], direction)
    rel = np.asarray(info["object_pos"][close], dtype=np.float64) - np.asarray(info["ee_pos"][close], dtype=np.float64)
    row.update(
        close_time_s=float(times[close]),
        along_mm=1000.0 * float(rel @ direction),
        across_mm=1000.0 * float(rel @ across_dir),
        vertical_mm=1000.0 * float(rel[2]),
        gap_mm=1000.0 * float(info["gripper_opening"][close]),
        rpm_at_close=float(rpm[close]),
    )
    if change is not None and close >= change:
        since = float(times[close] - times[change])
        gain = (float(rpm[close]) - float(rpm[0])) * speed_per_rpm
        row.update(since_change_s=since, ignored_change_mm=1000.0 * gain * since)
    else:
        row.update(since_change_s=None, ignored_change_mm=None)
    return row


def end_state(log: TrialLog) -> dict[str, Any]:
    """How a trial ends: the object's height above its resting height [mm], whether it lies between
    the fingers, and for how many trailing steps every sent j1..j4 command stayed within
    :data:`STILL_RAD` of the one before (the arm standing still)."""
    info, n = log.info, log.steps
    if n == 0:
        return {"end_height_mm": None, "end_between": None, "still_steps": 0}
    moving = np.abs(np.diff(np.asarray(log.commands[:, :4], dtype=np.float64), axis=0)).max(axis=1) >= STILL_RAD
    still = int(np.argmax(moving[::-1])) if moving.any() else n - 1
    return {"end_height_mm": 1000.0 * float(info["object_height"][-1]),
            "end_between": bool(info["object_between_fingers"][-1]), "still_steps": still}


def stalled(df: pd.DataFrame) -> pd.Series:
    """Failed trials that ended holding the object between the fingers, the arm still for :data:`STALL_STEPS`."""
    return (df.success == 0) & df.end_between.eq(True) & (df.still_steps >= STALL_STEPS)


def summarise(logs: list[TrialLog], arm: ArmFacts, labels: LabelConfig, speed_per_rpm: float) -> list[dict[str, Any]]:
    return [closing_geometry(log, arm, labels, speed_per_rpm) for log in logs]


def run_policy(name: str, source: str, params: Mapping[str, Any], conditions: Sequence[str], lanes: Sequence[str],
               trials: int, workers: int, batch_size: int) -> pd.DataFrame:
    """Every trial of ``conditions`` x ``lanes`` x ``trials`` with Table I's seeds, as closing rows."""
    world = WorldConfig.from_dict(params["world"])
    raw = dict(params["eval"])
    raw.pop("checkpoint", None)
    table1 = dict(raw["tasks"]["table1"], conditions=list(conditions), lanes=list(lanes), trials=int(trials))
    raw.update(run_tasks=["table1"], tasks={**raw["tasks"], "table1": table1}, workers=workers,
               batch_size=batch_size, record_images=False, record="none")
    cfg = eval_config_from_mapping(raw, world=world)
    specs = build_trials(cfg.grid)
    env = make_sim_env(world, specs[0].episode_steps)
    try:
        arm = sim_arm_facts(env)
    finally:
        env.close()
    jobs = [TrialJob(t.trial_seed, sim_reset_options(t, world=world, events=cfg.events), t.episode_steps, {"task": t.task})
            for t in specs]
    batches = make_batches(jobs, cfg.vector.batch_size)
    factory = functools.partial(make_policy, source)
    out: dict[int, list[dict[str, Any]]] = {}
    summary = functools.partial(summarise, arm=arm, labels=cfg.labels, speed_per_rpm=float(world.belt_speed(1.0)))
    vector = VectorConfig(workers=workers, batch_size=cfg.vector.batch_size)
    for key, rows in run_batches({k: [jobs[i] for i in b] for k, b in enumerate(batches)},
                                 factory, functools.partial(make_sim_env, world), summary, cfg.loop, vector):
        out[key] = rows
    rows = []
    for key, batch in enumerate(batches):
        for i, geometry in zip(batch, out[key]):
            t = specs[i]
            rows.append({"policy": name, "condition": t.condition, "lane": t.lane, "trial": t.trial,
                         "trial_seed": t.trial_seed, **geometry})
    return pd.DataFrame(rows, columns=list(COLUMNS))


#: The gripper oracle closes once the object's along-belt offset from the fingertips, one control
#: step ahead, is within this [m] (within the labels' 15 mm alignment tolerance).
ORACLE_ALONG_M = 0.010
#: The prefix of a ``--policy`` source whose gripper the oracle drives.
ORACLE_PREFIX = "gripper-oracle:"


class GripperOracle:
    """A trained policy's arm with a gripper closed by the simulator's state (a diagnostic, sim only).

    Each row closes, and stays closed, at the first step at which ``object_between_fingers`` holds
    and the object's offset from the fingertips along the belt (world x, the belt's direction of
    travel), extrapolated by its change since the previous step, is within :data:`ORACLE_ALONG_M`
    or crosses zero; before that the gripper command is held open. The open and closed values are
    the ideal controller's (``movgrasp.teleop.ideal.IdealConfig``), which grasps every Table I trial.
    """

    def __init__(self, policy: Any) -> None:
        from movgrasp.teleop.ideal import IdealConfig

        self.policy = policy
        ideal = IdealConfig()
        self.open_value, self.closed_value = ideal.gripper_open, ideal.gripper_close
        self.infos: list[Mapping[str, Any]] = []
        self.reset(1)

    def reset(self, batch_size: int = 1) -> None:
        self.policy.reset(batch_size)
        self.closed = np.zeros(batch_size, dtype=bool)
        self.previous = np.full(batch_size, np.nan)

    def observe_info(self, infos: Sequence[Mapping[str, Any]]) -> None:
        self.infos = list(infos)

    def step(self, image: Any, joints: np.ndarray) -> np.ndarray:
        commands = np.array(self.policy.step(image, joints), dtype=np.float32)
        rows = commands.reshape(len(self.closed), -1)
        for i, info in enumerate(self.infos):
            along = float(info["object_pos"][0] - info["ee_pos"][0])
            ahead = along + (along - self.previous[i]) if np.isfinite(self.previous[i]) else along
            self.previous[i] = along
            if not self.closed[i] and bool(info["object_between_fingers"]):
                self.closed[i] = abs(ahead) <= ORACLE_ALONG_M or np.sign(ahead) != np.sign(along)
            rows[i, 4] = self.closed_value if self.closed[i] else self.open_value
        return rows.reshape(commands.shape)


def make_policy(source: str) -> Any:
    """The policy of a ``--policy`` source: ``ideal``, ``gripper-oracle:<checkpoint>`` or a checkpoint."""
    if source == "ideal":
        return IdealPolicy()
    if source.startswith(ORACLE_PREFIX):
        return GripperOracle(load_policy(source[len(ORACLE_PREFIX):]))
    return load_policy(source)


def _median(values: pd.Series) -> str:
    values = pd.to_numeric(values, errors="coerce").dropna()
    return f"{values.median():+.0f}" if len(values) else "–"


def summary_markdown(df: pd.DataFrame) -> str:
    """Per policy and condition: successes, and median offsets [mm] at closing of successes | failures."""
    lines = ["| policy | condition | grasped | closed | along, held \\| failed | across, held \\| failed | "
             "vertical, held \\| failed | ignored-change travel, failed | stalled | failures |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for (policy, condition), g in df.groupby(["policy", "condition"], sort=False):
        held, failed = g[g.success == 1], g[g.success == 0]
        labels = failed.failure.value_counts()
        lines.append(
            f"| {policy} | {condition} | {len(held)}/{len(g)} | {int(g.close_step.notna().sum())} | "
            f"{_median(held.along_mm)} \\| {_median(failed.along_mm)} | {_median(held.across_mm)} \\| {_median(failed.across_mm)} | "
            f"{_median(held.vertical_mm)} \\| {_median(failed.vertical_mm)} | {_median(failed.ignored_change_mm)} | "
            f"{int(stalled(g).sum())} | "
            + ", ".join(f"{k} {v}" for k, v in labels.items()) + " |"
        )
    return "\n".join(lines) + "\n"


def draw(df: pd.DataFrame, path: Path, align_tolerance_mm: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    policies = list(dict.fromkeys(df.policy))
    conditions = list(dict.fromkeys(df.condition))
    steps = [c for c in conditions if c.startswith("step-")]
    cols = len(conditions) + len(steps)
    fig, axes = plt.subplots(len(policies), cols, figsize=(2.9 * cols, 2.7 * len(policies)), squeeze=False)
    colours = {"": "tab:green", "knocked": "tab:red", "late": "tab:orange", "early": "tab:purple",
               "dropped": "tab:blue", "no_reach": "tab:gray", "nan_action": "black"}
    for r, policy in enumerate(policies):
        for c, condition in enumerate(conditions + steps):
            ax = axes[r][c]
            g = df[(df.policy == policy) & (df.condition == condition)]
            timing = c >= len(conditions)
            for failure, part in g.groupby("failure"):
                if timing:
                    part = part[part.since_change_s.notna()]
                    ax.scatter(part.since_change_s, part.along_mm, s=9, c=colours.get(failure, "k"))
                else:
                    ax.scatter(part.along_mm, part.across_mm, s=9, c=colours.get(failure, "k"))
            if timing:
                span = pd.to_numeric(g.since_change_s, errors="coerce").dropna()
                if len(span):
                    t = np.linspace(0.0, float(span.max()), 20)
                    gain = pd.to_numeric(g.ignored_change_mm, errors="coerce") / span.reindex(g.index)
                    slope = float(gain.dropna().median()) if gain.notna().any() else 0.0
                    ax.plot(t, slope * t, "k--", lw=1)
                ax.axhspan(-align_tolerance_mm, align_tolerance_mm, color="0.9", zorder=0)
                ax.set_xlabel("closing - speed change [s]")
                ax.set_ylabel("along belt [mm]")
                ax.set_title(f"{policy}: {condition}, timing", fontsize=8)
            else:
                ax.axvspan(-align_tolerance_mm, align_tolerance_mm, color="0.9", zorder=0)
                ax.axhline(0, color="0.6", lw=0.5)
                ax.set_xlabel("along belt [mm] (+ passed)")
                ax.set_ylabel("across [mm] (+ far side)")
                ax.set_title(f"{policy}: {condition}  {int(g.success.sum())}/{len(g)}", fontsize=8)
            ax.tick_params(labelsize=7)
    from matplotlib.lines import Line2D

    present = [f for f in colours if f in set(df.failure)]
    handles = [Line2D([], [], ls="", marker="o", ms=4, color=colours[f], label=f or "held") for f in present]
    handles.append(Line2D([], [], ls="--", color="k", label="speed change ignored"))
    fig.legend(handles=handles, loc="upper right", fontsize=7, ncol=len(handles))
    fig.suptitle("Object minus fingertips at the judged closing (shaded: the along-belt alignment tolerance)",
                 fontsize=9, x=0.3)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: Steps before the sequence's closing (and the closing itself) that ``near_close_mm`` averages.
NEAR_CLOSE_STEPS = 5


def demo_close_step(commands: np.ndarray) -> int | None:
    """The step at which a demonstration closes the gripper (the training loss's rule, ``close_steps``)."""
    import torch

    from movgrasp.models.batches import close_steps

    c = torch.from_numpy(np.asarray(commands, dtype=np.float64)[None])
    step = int(close_steps(c, torch.ones(c.shape[:2], dtype=torch.bool))[0])
    return step if step >= 0 else None


#: The reference predictors of the offline fit (their names in ``fit.csv``'s ``policy`` column).
HOLD, PREVIOUS_COMMAND = "hold", "previous command"


class HoldReference:
    """A reference 'policy' whose command is the measured joints it is given: it knows nothing of the motion."""

    def reset(self, batch_size: int = 1) -> None:
        pass

    def step(self, image: Any, joints: np.ndarray) -> np.ndarray:
        return np.asarray(joints, dtype=np.float64)


class PreviousCommandReference:
    """A reference that sends the sequence's own previous command: the demonstration one step late."""

    def __init__(self, commands: np.ndarray) -> None:
        self.commands, self.t = np.asarray(commands, dtype=np.float64), 0

    def reset(self, batch_size: int = 1) -> None:
        self.t = 0

    def step(self, image: Any, joints: np.ndarray) -> np.ndarray:
        out = self.commands[max(self.t - 1, 0)]
        self.t += 1
        return out


def _close_offset(outputs: np.ndarray, close: int | None) -> int | None:
    """Steps from the sequence's closing to the first of ``outputs`` [T, J] past the gripper's midpoint."""
    if close is None:
        return None
    step = demo_close_step(outputs)
    return None if step is None else step - close


def sequence_fit(policy: Any, ds: SequenceDataset, i: int, mode: str) -> dict[str, Any]:
    """Tool-point error [mm] of ``policy``'s commands on sequence ``i`` of ``ds``, ``teacher`` or ``free``.

    ``close_offset_steps``: the policy's closing (the loss's rule applied to its commands, as
    sent) minus the sequence's; positive is late.
    """
    steps = int(ds.mask[i].sum())
    frames, joints, commands = ds.images(i)[:steps], ds.joints[i, :steps], ds.commands[i, :steps]
    policy.reset(1)
    outputs, previous = [], joints[0]
    for t in range(steps):
        given = joints[t] if mode == "teacher" else previous
        out = np.asarray(policy.step(frames[t], np.asarray(given, np.float32)), dtype=np.float64).reshape(-1)
        outputs.append(out)
        previous = out
    outputs = np.stack(outputs)
    err = np.asarray([1000.0 * float(np.linalg.norm(forward(o) - forward(c))) for o, c in zip(outputs, commands)])
    close = demo_close_step(commands)
    near = err[max(close - NEAR_CLOSE_STEPS, 0): close + 1] if close is not None else err[:0]
    return {"mode": mode, "close_step": close, "mean_mm": float(err.mean()),
            "near_close_mm": float(near.mean()) if near.size else None,
            "max_near_close_mm": float(near.max()) if near.size else None,
            "close_offset_steps": _close_offset(outputs, close), "outputs": outputs}


def _continuous_gripper(policy: Any) -> Any:
    """The same policy sending its gripper as predicted (no hysteresis): where the prediction itself switches."""
    import dataclasses

    ck = policy.checkpoint
    gripper = dataclasses.replace(ck.model_config.gripper, mode="continuous")
    return type(policy)(dataclasses.replace(ck, model_config=dataclasses.replace(ck.model_config, gripper=gripper)))


def _first_past(closing: np.ndarray, fraction: float) -> int | None:
    """The first step at which ``closing`` (0 open .. 1 closed) exceeds ``fraction``; None if it never does."""
    past = np.flatnonzero(closing > fraction)
    return int(past[0]) if past.size else None


def dataset_fit(name: str, source: str, ds: SequenceDataset) -> pd.DataFrame:
    """The offline fit of ``source`` (a checkpoint, or :data:`HOLD` / :data:`PREVIOUS_COMMAND`) on every sequence.

    Fed the measured joints, a policy's joint outputs do not depend on how it sends the
    gripper, so a hysteresis policy runs once with its gripper as predicted: the predicted
    gripper gives both its closing as sent (past ``close_above``) and at the midpoint.
    """
    lanes = [src["meta"].get("lane") for src in ds.meta["sources"]]
    hysteresis = None
    if source in (HOLD, PREVIOUS_COMMAND):
        runs = [(i, "teacher", HoldReference() if source == HOLD else PreviousCommandReference(ds.commands[i]))
                for i in range(len(ds))]
    else:
        from movgrasp.models import Policy

        policy = Policy.from_checkpoint(source)
        teacher = policy
        if policy.checkpoint.model_config.gripper.mode != "continuous" and policy.joint_input == "measured":
            teacher, hysteresis = _continuous_gripper(policy), policy.checkpoint.model_config.gripper
            opened = float(policy.checkpoint.normalizer.upper[-1])
            closed = float(policy.checkpoint.normalizer.lower[-1])
        runs = [(i, mode, teacher if mode == "teacher" else policy) for mode in ("teacher", "free") for i in range(len(ds))]
    rows = []
    for i, mode, runner in runs:
        fit = sequence_fit(runner, ds, i, mode)
        outputs = fit.pop("outputs")
        fit["mid_close_offset_steps"] = None
        if mode == "teacher" and hysteresis is not None and fit["close_step"] is not None:
            closing = (opened - outputs[:, -1]) / (opened - closed)
            sent, mid = _first_past(closing, hysteresis.close_above), _first_past(closing, 0.5)
            fit["close_offset_steps"] = None if sent is None else sent - fit["close_step"]
            fit["mid_close_offset_steps"] = None if mid is None else mid - fit["close_step"]
        rows.append({"policy": name, "sequence": i, "lane": lanes[int(ds.source[i])],
                     "speed_ratio": float(ds.speed_ratio[i]), "delay_steps": int(ds.delay_steps[i]), **fit})
    return pd.DataFrame(rows)


def _offsets(values: pd.Series) -> str:
    """Counts per closing offset, e.g. '0: 9, +1: 18'; '–' when none closed."""
    counts = values.dropna().astype(int).value_counts().sort_index()
    return ", ".join(f"{k:+d}: {n}" if k else f"0: {n}" for k, n in counts.items()) or "–"


def fit_summary_markdown(df: pd.DataFrame) -> str:
    """Per policy and input: median errors [mm] and how many sequences close how many steps off."""
    lines = ["| policy | input | whole sequence [mm] | near the closing [mm] | closes (steps after the sequence), as sent "
             "| closes at the predicted gripper's midpoint |", "|---|---|---:|---:|---|---|"]
    for (policy, mode), g in df.groupby(["policy", "mode"], sort=False):
        mid = _offsets(g.mid_close_offset_steps) if g.mid_close_offset_steps.notna().any() else "–"
        lines.append(f"| {policy} | {mode} | {g.mean_mm.median():.1f} | {g.near_close_mm.median():.1f} | "
                     f"{_offsets(g.close_offset_steps)} | {mid} |")
    return "\n".join(lines) + "\n"


def fit_markdown(df: pd.DataFrame) -> str:
    """Median tool-point error [mm] per policy, mode, lane and speed ratio: whole sequence | near the closing."""
    lines = ["| policy | input | lane | ratio 1 | ratio 1.5 | ratio 2 |", "|---|---|---|---:|---:|---:|"]
    for (policy, mode, lane), g in df.groupby(["policy", "mode", "lane"], sort=False):
        cells = []
        for ratio in (1.0, 1.5, 2.0):
            r = g[np.isclose(g.speed_ratio, ratio)]
            cells.append(f"{r.mean_mm.median():.0f} \\| {r.near_close_mm.median():.0f}" if len(r) else "–")
        lines.append(f"| {policy} | {mode} | {lane} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def keypoint_resolution(name: str, source: str, slow_dir: Path, world: WorldConfig) -> list[dict[str, Any]]:
    """Per slow demonstration: keypoint map size, median peak attention per keypoint, mm per pixel, read-out error."""
    import torch

    from movgrasp.analysis.attention import object_x
    from movgrasp.data.episode import list_episodes, read_episode
    from movgrasp.models import Policy
    from movgrasp.models.encoders import KeypointEncoder, image_input

    policy = Policy.from_checkpoint(source)
    encoder = policy.model.encoder
    if not isinstance(encoder, KeypointEncoder):
        return []
    rows = []
    for path in list_episodes(slow_dir):
        episode = read_episode(path)
        images = episode.images
        x_px = object_x(images) * (images.shape[2] - 1)
        motion = np.diff(x_px)
        moving = motion[np.abs(motion) > 0.3]  # steps on which the object moves in the image
        step_mm = 1000.0 * world.belt_speed(float(episode.meta["belt_rpm"])) / float(episode.meta["fps"])
        mm_per_px = step_mm / abs(float(np.median(moving))) if moving.size else float("nan")
        with torch.inference_mode():
            frames = image_input(torch.from_numpy(np.ascontiguousarray(images)))
            features = policy.model.encode(frames).numpy().astype(np.float64)
            maps = encoder.keypoint_maps(encoder.convs(frames))
            f, k, h, w = maps.shape
            peak = torch.softmax(maps.reshape(f, k, h * w) / encoder.softmax.temperature, dim=-1).max(-1).values.numpy()
        seen = ~np.isnan(x_px)
        design = np.column_stack([features[seen], np.ones(int(seen.sum()))])
        coef, *_ = np.linalg.lstsq(design, x_px[seen], rcond=None)
        rms_px = float(np.sqrt(np.mean((design @ coef - x_px[seen]) ** 2)))
        rows.append({"policy": name, "demonstration": path.stem, "maps": f"{h}x{w}",
                     "peak_weight": " ".join(f"{v:.2f}" for v in np.median(peak, axis=0)),
                     "mm_per_px": mm_per_px, "readout_rms_px": rms_px, "readout_rms_mm": rms_px * mm_per_px})
    return rows


def keypoints_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    lines = ["| policy | demonstration | maps | median peak weight per keypoint | mm / px | object-x read-out error |",
             "|---|---|---|---|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['policy']} | {r['demonstration']} | {r['maps']} | {r['peak_weight']} | {r['mm_per_px']:.2f} | "
                     f"{r['readout_rms_px']:.2f} px = {r['readout_rms_mm']:.1f} mm |")
    return "\n".join(lines) + "\n"


def fit_over_epochs(runs: Sequence[Path], ds: SequenceDataset) -> pd.DataFrame:
    """:func:`dataset_fit` of every saved epoch and ``best`` of each run folder (``epoch`` -1: best)."""
    frames = []
    for run in runs:
        checkpoints = sorted((run / "epochs").glob("epoch-*.ckpt")) + [run / "best.ckpt"]
        for ck in checkpoints:
            fit = dataset_fit(f"{run.name}:{ck.stem}", str(ck), ds)
            fit["run"] = run.name
            fit["epoch"] = int(ck.stem.split("-")[1]) if ck.stem.startswith("epoch-") else -1
            frames.append(fit)
    return pd.concat(frames, ignore_index=True)


def draw_fit_epochs(df: pd.DataFrame, path: Path) -> None:
    """Median tool-point error per saved epoch: near the closing (solid) and over the sequence (dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.4), sharey=True)
    for ax, mode in zip(axes, ("teacher", "free")):
        for i, (run, g) in enumerate(df[(df["mode"] == mode) & (df.epoch >= 0)].groupby("run")):
            m = g.groupby("epoch")[["near_close_mm", "mean_mm"]].median()
            colour = f"C{i}"
            ax.plot(m.index, m.near_close_mm, "-o", ms=3, color=colour, label=f"{run}: near the closing")
            ax.plot(m.index, m.mean_mm, "--", color=colour, label=f"{run}: whole sequence")
        ax.set_xlabel("epoch")
        ax.set_title({"teacher": "fed the sequence's measured joints", "free": "fed its own previous command"}[mode], fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("tool point from the sequence's command [mm]")
    axes[0].legend(fontsize=6)
    fig.suptitle("Fit of the training sequences per saved epoch (median over the 27 sequences; "
                 f"near the closing: the {NEAR_CLOSE_STEPS} steps before it and the closing)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", type=Path, default=Path("params.yaml"), help="the composed config (world, eval)")
    ap.add_argument("--policy", action="append", default=[], metavar="NAME=CHECKPOINT",
                    help="a label and a checkpoint file, NAME=gripper-oracle:CHECKPOINT (its arm, the oracle's gripper) "
                         "or NAME=ideal for the ground-truth controller (repeatable)")
    ap.add_argument("--conditions", nargs="+", default=["fixed-50", "fixed-100", "step-50-100", "step-100-50"])
    ap.add_argument("--lanes", nargs="+", default=["A", "B", "C", "D", "E"])
    ap.add_argument("--trials", type=int, default=10, help="trials per (condition, lane): Table I's first ones")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--batch-size", type=int, default=10)
    ap.add_argument("--dataset", type=Path, help="a training dataset (npz): also the offline fit on its sequences")
    ap.add_argument("--slow", type=Path, help="the slow demonstrations (data/raw/slow): the keypoints' resolution")
    ap.add_argument("--fit-epochs", type=Path, nargs="+", default=[], metavar="RUN",
                    help="run folders (models/<run>): the offline fit of each saved epoch (needs --dataset)")
    ap.add_argument("--offline-only", action="store_true", help="only the parts without the twin (--dataset, --slow)")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch CPU threads (1, as the pipeline's stages pin; beside other jobs more threads only contend)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    if args.threads < 1:
        raise SystemExit(f"--threads {args.threads}: must be >= 1")
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(args.threads)
    try:
        _run(args)
    finally:
        torch.set_num_threads(threads)


def _run(args: argparse.Namespace) -> None:
    params = yaml.safe_load(args.params.read_text())
    world = WorldConfig.from_dict(params["world"])
    policies = []
    for item in args.policy:
        name, sep, source = item.partition("=")
        if not sep or not name or not source:
            raise SystemExit(f"--policy {item!r}: expected NAME=CHECKPOINT or NAME=ideal")
        path = source[len(ORACLE_PREFIX):] if source.startswith(ORACLE_PREFIX) else source
        if source != "ideal" and not Path(path).is_file():
            raise SystemExit(f"--policy {item!r}: {path} is not a file")
        policies.append((name, source))
    if not policies and not args.fit_epochs:
        raise SystemExit("give at least one --policy NAME=CHECKPOINT, or --fit-epochs RUN ... with --dataset")
    if args.fit_epochs and args.dataset is None:
        raise SystemExit("--fit-epochs needs --dataset (the training sequences to fit)")
    for run in args.fit_epochs:
        if not (run / "best.ckpt").is_file():
            raise SystemExit(f"--fit-epochs {run}: no best.ckpt (a run folder of the train stage)")
    if args.dataset is not None and not args.dataset.is_file():
        raise SystemExit(f"--dataset {args.dataset}: not a file")
    if args.slow is not None and not args.slow.is_dir():
        raise SystemExit(f"--slow {args.slow}: not a folder")
    trained = [(name, source) for name, source in policies if source != "ideal" and not source.startswith(ORACLE_PREFIX)]
    args.out.mkdir(parents=True, exist_ok=True)

    # Without the twin: the fit of the training sequences, per policy and per saved epoch; the keypoints.
    if args.dataset is not None:
        dataset = load_dataset(args.dataset)
        if trained:
            sources = trained + [(HOLD, HOLD), (PREVIOUS_COMMAND, PREVIOUS_COMMAND)]
            fit = pd.concat([dataset_fit(name, source, dataset) for name, source in sources], ignore_index=True)
            fit.to_csv(args.out / "fit.csv", index=False, float_format="%.3f")
            (args.out / "fit.md").write_text(fit_markdown(fit))
            (args.out / "fit_summary.md").write_text(fit_summary_markdown(fit))
            print(fit_summary_markdown(fit))
        if args.fit_epochs:
            epochs = fit_over_epochs(args.fit_epochs, dataset)
            epochs.to_csv(args.out / "fit_epochs.csv", index=False, float_format="%.3f")
            draw_fit_epochs(epochs, args.out / "fit_epochs.png")
    if args.slow is not None:
        rows = [r for name, source in trained for r in keypoint_resolution(name, source, args.slow, world)]
        (args.out / "keypoints.md").write_text(keypoints_markdown(rows))
        print(keypoints_markdown(rows))
    if not policies or args.offline_only:
        return

    # In the twin: Table I's cells with Table I's trial seeds.
    frames = [run_policy(name, source, params, args.conditions, args.lanes, args.trials, args.workers, args.batch_size)
              for name, source in policies]
    df = pd.concat(frames, ignore_index=True)
    df.to_csv(args.out / "closing.csv", index=False, float_format="%.4f")
    table = summary_markdown(df)
    (args.out / "closing.md").write_text(table)
    draw(df, args.out / "closing.png", 1000.0 * float(params["eval"]["labels"]["align_tolerance"]))
    print(table)


if __name__ == "__main__":
    main()
