"""`python -m movgrasp.parallel_repro`: independent stages at once, upstream first, DVC's
lock file.

The scheduler is tested against a stand-in for the DVC processes on a simulated clock
(ordering, the job limit, lock retries, the first failure, skipping); the whole tool
against real DVC on a four-stage pipeline of shell commands (its lock file equals a serial
`dvc repro`'s, a held per-path lock is waited out, a failure stops the other stage). The
small paper pipeline, serial against parallel, is in test_smoke.py.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import pytest
import yaml
from dvc.fs import localfs
from dvc.lock import FAILED_TO_LOCK_MESSAGE, LockError
from dvc.rwlock import rwlock

from movgrasp.parallel_repro import (
    LOCK_BUSY,
    Plan,
    StageFailed,
    default_jobs,
    retry_on_lock,
    run_plan,
    serial_lock_order,
    stage_env,
)

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent

# --- the scheduler, with stand-in jobs on a simulated clock ------------------------------

RUNS = ("a", "b", "c")
#: The paper pipeline's shape: teach -> augment -> replay, train@r -> validate@r -> evaluate@r -> report.
UPSTREAM = {
    "teach": set(),
    "augment": {"teach"},
    "replay": {"augment"},
    **{f"train@{r}": {"teach", "augment"} for r in RUNS},
    **{f"validate@{r}": {f"train@{r}"} for r in RUNS},
    **{f"evaluate@{r}": {f"validate@{r}"} for r in RUNS},
    "report": {"replay", "teach"} | {f"{s}@{r}" for s in ("train", "evaluate", "validate") for r in RUNS},
}
ORDER = ("teach", "augment", "replay", *(f"{s}@{r}" for s in ("train", "validate", "evaluate") for r in RUNS), "report")


def plan(changed=ORDER) -> Plan:
    return Plan(ORDER, {s: frozenset(u) for s, u in UPSTREAM.items()}, frozenset(changed))


class FakeJob:
    def __init__(self, world: "FakeDvc", stage: str, ends: float, code: int, output: str):
        self.world, self.stage, self.ends, self.code, self._output = world, stage, ends, code, output
        self.stopped = False

    def poll(self):
        if self.stopped:
            return -2
        if self.world.now < self.ends:
            return None
        if (self.stage, self.ends) not in self.world.ended:
            self.world.ended.add((self.stage, self.ends))
            self.world.events.append((self.world.now, "end", self.stage))
        return self.code

    def output(self):
        return self._output

    def stop(self):
        self.stopped = True
        self.world.events.append((self.world.now, "stop", self.stage))


class FakeDvc:
    """Stand-in DVC processes: each attempt of a stage takes ``seconds[stage]`` (default 1)
    on a clock that moves only when the scheduler sleeps, and ends with the next of
    ``attempts[stage]`` (exit status, output), else (0, "Running stage ...")."""

    def __init__(self, seconds=None, attempts=None):
        self.now = 0.0
        self.seconds = seconds or {}
        self.attempts = {k: list(v) for k, v in (attempts or {}).items()}
        self.events: list[tuple[float, str, str]] = []
        self.ended: set = set()
        self.jobs: dict[str, list[FakeJob]] = defaultdict(list)

    def clock(self):
        return self.now

    def sleep(self, seconds):
        self.now += seconds

    def start(self, stage):
        code, output = self.attempts[stage].pop(0) if self.attempts.get(stage) else (0, f"Running stage '{stage}':")
        job = FakeJob(self, stage, self.now + self.seconds.get(stage, 1.0), code, output)
        self.jobs[stage].append(job)
        self.events.append((self.now, "start", stage))
        return job

    def times(self, kind):
        return {s: t for t, k, s in self.events if k == kind}

    def starts(self):
        return [s for _, k, s in self.events if k == "start"]

    def most_at_once(self):
        level = peak = 0
        for _, kind, _ in sorted(self.events, key=lambda e: (e[0], e[1] != "end")):
            level += {"start": 1, "end": -1, "stop": -1}[kind]
            peak = max(peak, level)
        return peak


def run(world: FakeDvc, jobs: int, the_plan: Plan | None = None, **kwargs):
    lines: list[str] = []
    outcome = run_plan(the_plan or plan(), jobs, world.start, log=lines.append, clock=world.clock,
                       sleep=world.sleep, poll_s=0.125, **kwargs)
    return outcome, lines


def test_independent_stages_run_at_once_each_after_its_upstream():
    world = FakeDvc(seconds={f"train@{r}": 10.0 for r in RUNS})
    outcome, _ = run(world, jobs=2)
    starts, ends = world.times("start"), world.times("end")
    assert set(starts) == set(ORDER) and sorted(outcome.ran) == sorted(ORDER)
    for stage, ups in UPSTREAM.items():
        assert all(ends[up] <= starts[stage] for up in ups), stage
    assert world.most_at_once() == 2
    # replay and the first training start as augment ends; the third training waits for
    # a free slot; the validations and evaluations fill the other slot meanwhile, and the third
    # run's two wait for its training: 25 s (in series: 40 s)
    assert starts["replay"] == starts["train@a"] == ends["augment"] == 2.0
    assert starts["train@b"] == ends["replay"] and starts["train@c"] == ends["train@a"]
    assert ends["report"] == 25.0


def test_one_job_runs_the_stages_in_dvc_serial_order():
    world = FakeDvc()
    run(world, jobs=1)
    assert world.starts() == list(ORDER)
    assert world.most_at_once() == 1


def test_more_jobs_than_ready_stages_never_starts_a_stage_early():
    world = FakeDvc(seconds={"augment": 5.0})
    run(world, jobs=16)
    starts, ends = world.times("start"), world.times("end")
    assert min(starts[s] for s in ORDER if s not in ("teach", "augment")) >= ends["augment"]
    assert world.most_at_once() == 4  # replay and the trainings (4), then 3 validations, then 3 evaluations


def test_a_busy_lock_is_retried_with_backoff_and_the_pipeline_goes_on():
    rw_busy = "ERROR: failed to reproduce 'train@b': '/r/models/b/best.ckpt' is busy, it is being blocked by:\n  (PID 9): dvc"
    world = FakeDvc(attempts={"train@b": [(1, "ERROR: " + FAILED_TO_LOCK_MESSAGE), (1, rw_busy)]})
    outcome, lines = run(world, jobs=2)
    tries = world.jobs["train@b"]
    assert len(tries) == 3 and outcome.retries == 2
    # each retry waits 0.5 s, then 1 s, after the failed attempt ended
    assert tries[1].ends - 1.0 >= tries[0].ends + 0.5 - 1e-9
    assert tries[2].ends - 1.0 >= tries[1].ends + 1.0 - 1e-9
    assert world.times("start")["evaluate@b"] >= tries[2].ends
    assert sorted(outcome.ran) == sorted(ORDER)
    assert sum("busy" in line and "train@b" in line for line in lines) == 2


def test_a_lock_busy_for_longer_than_the_timeout_fails_naming_the_stage():
    world = FakeDvc(attempts={"train@a": [(1, FAILED_TO_LOCK_MESSAGE)] * 1000})
    with pytest.raises(StageFailed, match=r"'train@a'.*a DVC lock stayed busy for \d+ s") as failure:
        run(world, jobs=2, lock_timeout_s=30.0)
    assert failure.value.stage == "train@a"
    assert 30.0 <= world.now < 45.0
    assert "evaluate@a" not in world.starts()


def test_the_first_failure_stops_the_running_stages_and_starts_nothing_more():
    world = FakeDvc(seconds={"train@a": 50.0, "train@b": 2.0},
                    attempts={"train@b": [(1, "ERROR: failed to reproduce 'train@b': ... exited with 3")]})
    with pytest.raises(StageFailed, match=r"stage 'train@b' failed \(dvc exit status 1\)") as failure:
        run(world, jobs=2)
    assert "exited with 3" in failure.value.output
    # train@b started when replay ended; train@a, running beside it, is stopped
    assert world.jobs["train@a"][0].stopped and world.now < 50.0
    assert not {"train@c", "evaluate@a", "evaluate@b", "report"} & set(world.starts())


def test_interrupting_the_scheduler_stops_the_running_stages():
    world = FakeDvc(seconds={"train@a": 50.0})

    def sleep(seconds):
        world.now += seconds
        if world.now > 5.0:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_plan(plan(), 2, world.start, log=lambda _: None, clock=world.clock, sleep=sleep, poll_s=0.1)
    assert world.jobs["train@a"][0].stopped


def test_up_to_date_stages_are_skipped_without_a_process_unless_an_upstream_ran():
    # only train@a changed (say, its model's params): it, what reads it, and report run
    world = FakeDvc()
    outcome, lines = run(world, jobs=2, the_plan=plan(changed={"train@a"}))
    assert world.starts() == ["train@a", "validate@a", "evaluate@a", "report"]
    assert set(outcome.up_to_date) == set(ORDER) - set(world.starts())
    assert any(line.endswith("skip   teach  (up to date)") for line in lines)


def test_a_stage_dvc_finds_unchanged_does_not_wake_its_downstream():
    # train@a is handed to DVC (it changed), but DVC finds it up to date: validate@a and
    # evaluate@a stay as they are, and report only runs because it changed itself
    world = FakeDvc(attempts={"train@a": [(0, "Stage 'train@a' didn't change, skipping")]})
    outcome, _ = run(world, jobs=2, the_plan=plan(changed={"train@a", "report"}))
    assert world.starts() == ["train@a", "report"]
    assert outcome.ran == ["report"] and "train@a" in outcome.up_to_date


def test_plan_refuses_an_order_that_is_not_upstream_first():
    with pytest.raises(ValueError, match="'augment' depends on 'teach', which is not before it"):
        Plan(("augment", "teach"), {"augment": frozenset({"teach"}), "teach": frozenset()}, frozenset())
    with pytest.raises(ValueError, match="jobs must be >= 1"):
        run_plan(plan(), 0, FakeDvc().start)


def test_lock_busy_matches_what_dvc_prints(tmp_path):
    assert LOCK_BUSY.search(FAILED_TO_LOCK_MESSAGE)
    with rwlock(str(tmp_path), localfs, "holder", [], [str(tmp_path / "out")], False):
        with pytest.raises(LockError) as busy:
            with rwlock(str(tmp_path), localfs, "waiter", [str(tmp_path / "out")], [], False):
                pass
    assert LOCK_BUSY.search(str(busy.value))
    assert not LOCK_BUSY.search("ERROR: failed to reproduce 'train@a': failed to run: python -m movgrasp.train, exited with 2")


def test_planning_retries_while_a_lock_is_busy_then_gives_up():
    world, calls, lines = FakeDvc(), [], []

    def plan_once():
        calls.append(world.now)
        if len(calls) < 3:
            raise LockError(FAILED_TO_LOCK_MESSAGE)
        return "planned"

    assert retry_on_lock("planning", plan_once, log=lines.append, clock=world.clock, sleep=world.sleep) == "planned"
    assert calls == [0.0, 0.5, 1.5] and len(lines) == 2 and "retry 2 in 1.0 s" in lines[1]

    def always_busy():
        raise LockError(FAILED_TO_LOCK_MESSAGE)

    with pytest.raises(LockError, match=r"planning: a DVC lock stayed busy for \d+ s"):
        retry_on_lock("planning", always_busy, lock_timeout_s=20.0, log=lines.append, clock=world.clock,
                      sleep=world.sleep)
    assert 20.0 <= world.now - 1.5 < 30.0


def test_serial_lock_order_keeps_old_entries_and_appends_new_ones_in_dvc_order():
    serial = ["teach", "augment", "train@a", "train@b", "report"]
    # fresh: entries were appended as stages finished
    assert serial_lock_order(["teach", "augment", "train@b", "train@a", "report"], [], serial) == serial
    # existing entries stay where they were, as DVC updates them in place
    assert serial_lock_order(["train@a", "teach", "augment", "train@b"], ["train@a", "teach"], serial) == [
        "train@a", "teach", "augment", "train@b"]
    # entries of stages outside this repro are kept after ours
    assert serial_lock_order(["x", "teach"], [], ["teach"]) == ["teach", "x"]


def test_every_core_by_default_and_make_repro_uses_it():
    assert default_jobs() == os.cpu_count()
    makefile = (ROOT / "Makefile").read_text()
    recipe = makefile.split("\nrepro:", 1)[1].split("\n\n", 1)[0]
    assert "-m movgrasp.parallel_repro $(if $(JOBS),--jobs $(JOBS))" in recipe
    assert "\nJOBS ?=\n" in makefile


# --- the tool, with real DVC on a pipeline of shell commands ------------------------------

#: a -> x@b, x@c -> d. Each x@ sleeps (x@b longer, so x@c finishes and writes its dvc.lock
#: entry first), and appends its start and end to .dvc/tmp/times (no output of the
#: pipeline's, so those stay the same bytes). x@c exits 3 when the file `fail` exists.
DVC_YAML = """\
stages:
  a:
    cmd: echo alpha > a.txt
    outs: [a.txt]
  x:
    foreach: {{b: {sleep}, c: {short}}}
    do:
      cmd: >-
        echo "start ${{key}} $(date +%s.%N)" >> {times} &&
        if [ ${{key}} = c ] && [ -e fail ]; then exit 3; fi &&
        sleep ${{item}} && cat a.txt > ${{key}}.txt && echo ${{key}} >> ${{key}}.txt &&
        echo "end ${{key}} $(date +%s.%N)" >> {times}
      deps: [a.txt]
      outs: ['${{key}}.txt']
  d:
    cmd: cat b.txt c.txt > d.txt
    deps: [b.txt, c.txt]
    outs: [d.txt]
"""


TIMES = ".dvc/tmp/times"


def _run(cmd, cwd, check=True, timeout=300, preexec_fn=None):
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=stage_env(), timeout=timeout,
                          preexec_fn=preexec_fn)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(map(str, cmd))} failed:\n{proc.stdout}\n{proc.stderr}")
    return proc


def _tiny_repo(path: Path, sleep: float = 3.0) -> Path:
    path.mkdir(parents=True)
    (path / "dvc.yaml").write_text(DVC_YAML.format(times=TIMES, sleep=sleep, short=1))
    _run(["git", "init", "-q"], path)
    _run(["git", "config", "user.email", "t@localhost"], path)
    _run(["git", "config", "user.name", "t"], path)
    _run([BIN / "dvc", "init", "-q"], path)
    _run([BIN / "dvc", "config", "core.autostage", "true"], path)  # as this repository's
    (path / ".dvc" / "tmp").mkdir(exist_ok=True)
    # as in make_scratch_repo: DVC writes (and autostages) .dvc/.gitignore on first use
    (path / ".dvc" / ".gitignore").unlink()
    _run(["git", "add", "-A"], path)
    _run(["git", "commit", "-qm", "tiny"], path)
    return path


def _times(repo: Path) -> dict[str, tuple[float, float]]:
    rows = [line.split() for line in (repo / TIMES).read_text().splitlines()]
    return {item: (float(next(t for k, i, t in rows if k == "start" and i == item)),
                   float(next(t for k, i, t in rows if k == "end" and i == item))) for _, item, _ in rows}


def _parallel(repo: Path, *args: str, check=True, preexec_fn=None):
    return _run([sys.executable, "-m", "movgrasp.parallel_repro", *args], repo, check=check, preexec_fn=preexec_fn)


def _ignore_interrupt() -> None:
    """What a shell does to a background job (``make repro &``, a CI runner): SIGINT ignored."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.slow
def test_real_dvc_parallel_repro_equals_serial_and_waits_out_a_held_lock(tmp_path):
    serial = _tiny_repo(tmp_path / "serial")
    parallel = tmp_path / "parallel"
    shutil.copytree(serial, parallel, symlinks=True)
    held = tmp_path / "parallel-second"
    shutil.copytree(serial, held, symlinks=True)

    _run([BIN / "dvc", "repro"], serial)
    start = time.perf_counter()
    out = _parallel(parallel, "--jobs", "2").stdout
    seconds = time.perf_counter() - start
    lock = (serial / "dvc.lock").read_text()
    assert (parallel / "dvc.lock").read_text() == lock
    for name in ("a.txt", "b.txt", "c.txt", "d.txt"):
        assert (parallel / name).read_bytes() == (serial / name).read_bytes()
    assert _run(["git", "status", "--porcelain"], parallel).stdout == _run(["git", "status", "--porcelain"], serial).stdout
    (b0, b1), (c0, c1) = _times(parallel)["b"], _times(parallel)["c"]
    assert b0 < c1 and c0 < b1, "x@b and x@c did not overlap"
    assert list(yaml.safe_load(lock)["stages"]) == ["a", "x@b", "x@c", "d"]
    assert "dvc.lock: entries put back in serial order" in out, out  # x@c had finished first

    # a second run starts no process: every stage is up to date
    again = _parallel(parallel, "--jobs", "2").stdout
    assert "start" not in again and again.count("(up to date)") == 4, again
    print(f"tiny pipeline: parallel {seconds:.1f} s")

    # another process holds a read lock on x@b's output (so `dvc status` may read it, but
    # DVC may not write it) until x@b has found it busy: x@b is retried, then goes through
    ready, release = tmp_path / "holding", tmp_path / "release"
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time, pathlib; from dvc.rwlock import rwlock; from dvc.fs import localfs\n"
         "with rwlock(sys.argv[1], localfs, 'holder', [sys.argv[2]], [], False):\n"
         "    pathlib.Path(sys.argv[3]).touch()\n"
         "    deadline = time.time() + 120\n"
         "    while not pathlib.Path(sys.argv[4]).exists() and time.time() < deadline: time.sleep(0.05)",
         str(held / ".dvc" / "tmp"), str(held / "b.txt"), str(ready), str(release)],
        env=stage_env())
    try:
        while not ready.exists():
            assert holder.poll() is None, "the lock holder exited early"
            time.sleep(0.05)
        proc = subprocess.Popen([sys.executable, "-m", "movgrasp.parallel_repro", "--jobs", "2"], cwd=held,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=stage_env())
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if line.split("]", 1)[-1].startswith(" busy   x@b"):
                release.touch()
        assert proc.wait(60) == 0, "".join(lines)
    finally:
        release.touch()
        holder.wait(30)
    out = "".join(lines)
    assert "busy   x@b  (a DVC lock is held by another process; retry 1 in 0.5 s)" in out, out
    assert (held / "dvc.lock").read_text() == lock


@pytest.mark.slow
@pytest.mark.parametrize("interrupt", ["default", "ignored"])
def test_real_dvc_a_failing_stage_stops_the_other_and_names_itself(tmp_path, interrupt):
    """Also when the runner inherits SIGINT ignored: its stages get it back (else x@b's
    command outlives the SIGINT, DVC is killed by the SIGTERM after it and leaves its lock)."""
    # x@b sleeps 300 s: only a run that did not stop it lasts that long, however busy the
    # machine (the bound is logical, not a speed target); its output is never written.
    repo = _tiny_repo(tmp_path / "failing", sleep=300)
    (repo / "fail").touch()
    start = time.perf_counter()
    proc = _parallel(repo, "--jobs", "2", check=False, preexec_fn=_ignore_interrupt if interrupt == "ignored" else None)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert time.perf_counter() - start < 290, "x@b (300 s) was not stopped"
    assert not (repo / "b.txt").exists()
    last = proc.stderr.strip().splitlines()[-1]
    assert re.fullmatch(r"movgrasp parallel_repro: error: stage 'x@c' failed \(dvc exit status \d+\); "
                        r"the other stages were stopped", last), proc.stderr
    assert "exited with 3" in proc.stderr
    assert "stop   x@b" in proc.stdout
    lock = yaml.safe_load((repo / "dvc.lock").read_text())
    assert list(lock["stages"]) == ["a"]  # neither x@ nor d was recorded
    assert not (repo / ".dvc" / "tmp" / "rwlock").exists() or "x@" not in (repo / ".dvc" / "tmp" / "rwlock").read_text()


@pytest.mark.slow
def test_bad_target_and_bad_jobs_are_one_line_exit_2(tmp_path):
    repo = _tiny_repo(tmp_path / "bad")
    proc = _parallel(repo, "--jobs", "2", "nosuchstage", check=False)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith("movgrasp parallel_repro: error:") and "nosuchstage" in proc.stderr
    proc = _parallel(repo, "--jobs", "0", check=False)
    assert proc.returncode == 2 and "--jobs must be >= 1" in proc.stderr


@pytest.mark.slow
def test_real_dvc_prune_lock_drops_only_entries_of_stages_no_longer_defined(tmp_path):
    repo = _tiny_repo(tmp_path / "repo", sleep=0.1)
    _parallel(repo, "--jobs", "2")
    assert list(yaml.safe_load((repo / "dvc.lock").read_text())["stages"]) == ["a", "x@b", "x@c", "d"]
    # x@c leaves the pipeline: DVC itself keeps its lock entry (treeverse/dvc#5293)
    without_c = (DVC_YAML.format(times=TIMES, sleep=0.1, short=1).replace(", c: 1", "")
                 .replace("cat b.txt c.txt", "cat b.txt").replace("[b.txt, c.txt]", "[b.txt]"))
    (repo / "dvc.yaml").write_text(without_c)
    out = _parallel(repo, "--jobs", "2").stdout
    assert "dropped" not in out
    assert list(yaml.safe_load((repo / "dvc.lock").read_text())["stages"]) == ["a", "x@b", "x@c", "d"]
    lock = yaml.safe_load((repo / "dvc.lock").read_text())["stages"]
    out = _parallel(repo, "--jobs", "2", "--prune-lock").stdout
    assert "dvc.lock: dropped 1 entries of stages no longer defined (x@c)" in out, out
    pruned = yaml.safe_load((repo / "dvc.lock").read_text())["stages"]
    assert list(pruned) == ["a", "x@b", "d"] and all(pruned[k] == lock[k] for k in pruned)
    assert _run(["git", "diff", "--quiet", "dvc.lock"], repo, check=False).returncode == 0  # restaged (core.autostage)
    assert _run([BIN / "dvc", "status"], repo).stdout.strip() == "Data and pipelines are up to date."
