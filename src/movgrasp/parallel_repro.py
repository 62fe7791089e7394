"""``dvc repro`` on every core: the pipeline's independent stages run at the same time.

``dvc repro`` runs one stage at a time, and every stage here pins one torch thread, so a
serial repro leaves all cores but one idle through the trainings and evaluations. This
runs up to ``--jobs`` stages at once (default: every core, ``os.cpu_count()``), each as its
own ``dvc repro --single-item <stage>`` started once the stages it reads from are done::

    python -m movgrasp.parallel_repro [--jobs N] [--lock-timeout S] [--prune-lock] [targets ...]
    make repro              # every core
    make repro JOBS=1       # plain serial `dvc repro`

What it guarantees:

- **The stages a serial ``dvc repro <targets>`` would consider, decided by DVC.** The
  plan is DVC's own (``dvc.repo.reproduce.plan_repro`` on the same graph, frozen stages
  cut off as DVC does), and every stage that may need running is handed to DVC, which
  decides run / restore from the run cache / skip exactly as in a serial repro. Only a
  stage that ``dvc status`` reports up to date *and* none of whose direct upstream stages
  DVC ran is skipped here without starting a process (DVC would skip it too).
- **Upstream first.** A stage starts only once every stage it depends on has finished;
  at most ``--jobs`` run at once; ready stages start in DVC's serial order.
- **``dvc.lock`` as a serial repro leaves it.** Each DVC process writes its own stage's
  entry (under the repository lock, re-reading the file), so the entries and hashes are
  DVC's; new entries are appended in the order the stages *finished*, so at the end they
  are put back in serial order (entries that existed stay where they were, new ones
  follow in DVC's order), and restaged when ``core.autostage`` is on.
- **``--prune-lock``** also drops, after a run that succeeded, the lock entries of stages
  that no ``dvc.yaml`` defines any more (a ``foreach`` item removed from ``params.yaml``:
  DVC keeps those entries, treeverse/dvc#5293), so the lock lists only the pipeline's own
  stages. Off by default: without it the lock is exactly what a serial repro leaves.
- **The first failure stops everything**: the other stages are interrupted (SIGINT to
  each one's process group, as Ctrl-C would), the failed stage's output is printed,
  then one line naming it, and the exit status is 1 (2 for a bad target or option, 130
  on Ctrl-C, which stops the running stages the same way).

Locks: DVC holds the repository lock (``.dvc/tmp/lock``) while it collects, hashes and
commits, and releases it while a stage's command runs (``dvc.stage.decorators.
unlocked_repo``); that is what lets several ``dvc repro`` processes overlap. The children
are started with ``dvc --wait-for-lock``, so they queue for the repository lock instead of
giving up after DVC's 3 s, which after a finished command would throw its commit away.
A process that still fails on a lock (the repository lock, or a per-path read/write lock
of ``.dvc/tmp/rwlock``: ``'<path>' is busy``) is retried, after 0.5 s doubling to 8 s,
until it has been busy for ``--lock-timeout`` seconds (default 600).
"""

from __future__ import annotations

import argparse
import itertools
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Protocol, Sequence, TypeVar

T = TypeVar("T")

#: What DVC prints when a lock is held by another process: the repository lock
#: (``dvc.lock.FAILED_TO_LOCK_MESSAGE``) or a per-path read/write lock (``dvc.rwlock``).
LOCK_BUSY = re.compile(r"Unable to acquire lock|is busy, it is being blocked by")
#: What ``dvc repro`` prints for a stage it found up to date (``dvc.stage.Stage.reproduce``).
UP_TO_DATE = re.compile(r"didn't change, skipping")

EXIT_STAGE_FAILED = 1
EXIT_USER_ERROR = 2
#: First and longest wait before retrying a stage whose DVC process found a lock busy (s).
BACKOFF_S = (0.5, 8.0)


def default_jobs() -> int:
    """Every core: ``os.cpu_count()`` (1 where Python cannot tell)."""
    return os.cpu_count() or 1


@dataclass(frozen=True)
class Plan:
    """The stages ``dvc repro <targets>`` visits, and what is known before any runs.

    ``order``: stage addressings (``train@proposed-lstm-s0``) in DVC's serial order, which
    is topological (every stage after those it depends on). ``upstream``: each stage's
    direct upstream stages. ``changed``: the stages ``dvc status`` reported changed before
    anything ran. ``lock_entries``: for each lock file, the names of its entries in serial
    order (only used to put the file back in that order).
    """

    order: tuple[str, ...]
    upstream: Mapping[str, frozenset[str]]
    changed: frozenset[str]
    lock_entries: Mapping[Path, tuple[str, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        position = {stage: i for i, stage in enumerate(self.order)}
        if len(position) != len(self.order):
            raise ValueError(f"plan: a stage is listed twice in {list(self.order)}")
        if set(self.upstream) != set(self.order):
            raise ValueError("plan: upstream must name exactly the stages of the order")
        for stage, ups in self.upstream.items():
            for up in ups:
                if position.get(up, len(position)) >= position[stage]:
                    raise ValueError(f"plan: {stage!r} depends on {up!r}, which is not before it in the order")
        if not self.changed <= set(self.order):
            raise ValueError(f"plan: changed stages {sorted(self.changed - set(self.order))} are not in the order")


class Job(Protocol):
    """One started stage: a ``dvc repro --single-item`` process, or a stand-in in tests."""

    def poll(self) -> int | None:
        """The exit status once finished, else None."""

    def output(self) -> str:
        """Everything it printed (stdout and stderr); read once it has finished."""

    def stop(self) -> None:
        """Interrupt it and wait until it has exited."""


#: Starts a stage by its addressing and returns its job.
StartStage = Callable[[str], Job]


class StageFailed(Exception):
    """A stage's DVC process failed (``reason`` says why, ``output`` is what it printed)."""

    def __init__(self, stage: str, returncode: int, output: str, reason: str = ""):
        self.stage, self.returncode, self.output = stage, returncode, output
        why = f": {reason}" if reason else ""
        super().__init__(f"stage {stage!r} failed (dvc exit status {returncode}){why}")


@dataclass
class Outcome:
    """What a run did: stages DVC ran (or restored from its run cache) and stages left as
    they were, each in finishing order; seconds per started stage; lock retries."""

    ran: list[str] = field(default_factory=list)
    up_to_date: list[str] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    retries: int = 0


def run_plan(
    plan: Plan,
    jobs: int,
    start: StartStage,
    *,
    log: Callable[[str], None] = print,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    poll_s: float = 0.2,
    backoff_s: tuple[float, float] = BACKOFF_S,
    lock_timeout_s: float = 600.0,
) -> Outcome:
    """Run ``plan``'s stages, up to ``jobs`` at once, each after all its upstream stages.

    A stage that ``plan.changed`` does not name and none of whose upstream stages ran is
    skipped without being started. A job that exits non-zero having printed a lock error
    (:data:`LOCK_BUSY`) is started again after ``backoff_s[0]`` s, doubling up to
    ``backoff_s[1]``, until it has been busy for ``lock_timeout_s``; any other failure
    stops the running jobs and raises :class:`StageFailed`. So does Ctrl-C (re-raised).
    """
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    position = {stage: i for i, stage in enumerate(plan.order)}
    t0 = clock()
    waiting = list(plan.order)  # not started (or to be started again), in serial order
    running: dict[str, tuple[Job, float]] = {}
    finished: set[str] = set()
    produced: set[str] = set()  # stages DVC ran: their downstream stages go to DVC
    first_start: dict[str, float] = {}
    not_before: dict[str, float] = {}
    busy_since: dict[str, float] = {}
    attempts: dict[str, int] = {}
    outcome = Outcome()

    def say(verb: str, stage: str, note: str = "") -> None:
        log(f"[{clock() - t0:7.1f} s] {verb:<6} {stage}{'  ' + note if note else ''}")

    try:
        while waiting or running:
            progressed = False
            now = clock()
            for stage in list(waiting):
                if not plan.upstream[stage] <= finished:
                    continue
                if stage not in plan.changed and not plan.upstream[stage] & produced:
                    waiting.remove(stage)
                    finished.add(stage)
                    outcome.up_to_date.append(stage)
                    say("skip", stage, "(up to date)")
                    progressed = True
                elif len(running) < jobs and not_before.get(stage, now) <= now:
                    waiting.remove(stage)
                    running[stage] = (start(stage), now)
                    first_start.setdefault(stage, now)
                    say("start", stage, f"({len(running)} running)")
                    progressed = True
            for stage, (job, started) in list(running.items()):
                code = job.poll()
                if code is None:
                    continue
                progressed = True
                del running[stage]
                output = job.output()
                now = clock()
                if code == 0:
                    finished.add(stage)
                    outcome.seconds[stage] = now - first_start[stage]
                    if UP_TO_DATE.search(output):
                        outcome.up_to_date.append(stage)
                        say("done", stage, f"({now - started:.1f} s, up to date)")
                    else:
                        produced.add(stage)
                        outcome.ran.append(stage)
                        say("done", stage, f"({now - started:.1f} s)")
                    if output.strip():
                        log("\n".join("    " + line for line in output.rstrip().splitlines()))
                elif LOCK_BUSY.search(output):
                    busy = now - busy_since.setdefault(stage, started)
                    if busy >= lock_timeout_s:
                        raise StageFailed(stage, code, output, f"a DVC lock stayed busy for {busy:.0f} s")
                    attempts[stage] = attempts.get(stage, 0) + 1
                    delay = min(backoff_s[1], backoff_s[0] * 2 ** (attempts[stage] - 1))
                    not_before[stage] = now + delay
                    waiting.append(stage)
                    waiting.sort(key=position.__getitem__)
                    outcome.retries += 1
                    say("busy", stage, f"(a DVC lock is held by another process; retry {attempts[stage]} in {delay:.1f} s)")
                else:
                    raise StageFailed(stage, code, output)
            if not progressed:
                sleep(poll_s)
    except BaseException:
        for stage, (job, _) in running.items():
            say("stop", stage)
            job.stop()
        raise
    return outcome


# --- DVC: the plan, the processes, the lock file ------------------------------------------


def _dvc() -> str:
    """The ``dvc`` beside this interpreter (the venv's), else the first on PATH."""
    beside = Path(sys.executable).with_name("dvc")
    return str(beside) if beside.exists() else "dvc"


def stage_env() -> dict[str, str]:
    """The environment for DVC and the stages: dvc.yaml's commands call ``python``, which
    must be this interpreter's (the venv's), not the first on PATH."""
    return {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}


def retry_on_lock(what: str, body: Callable[[], T], *, lock_timeout_s: float = 600.0,
                  log: Callable[[str], None] = print, clock: Callable[[], float] = time.monotonic,
                  sleep: Callable[[float], None] = time.sleep, backoff_s: tuple[float, float] = BACKOFF_S) -> T:
    """``body()``, called again after the backoff while it raises DVC's ``LockError`` (the
    repository lock after DVC's own 3 s, or a path's read/write lock: ``dvc status`` takes
    read locks too), until the lock has been busy for ``lock_timeout_s``."""
    from dvc.lock import LockError

    first = clock()
    for attempt in itertools.count(1):
        try:
            return body()
        except LockError as exc:
            if clock() - first >= lock_timeout_s:
                raise LockError(f"{what}: a DVC lock stayed busy for {clock() - first:.0f} s: {exc}") from exc
            delay = min(backoff_s[1], backoff_s[0] * 2 ** (attempt - 1))
            log(f"{what}: a DVC lock is held by another process; retry {attempt} in {delay:.1f} s")
            sleep(delay)
    raise AssertionError("unreachable")


def plan_pipeline(root: Path, targets: Sequence[str] = ()) -> Plan:
    """DVC's plan for ``dvc repro <targets>`` in ``root`` and ``dvc status`` of each stage
    (raises DVC's ``LockError`` if another process holds a lock it needs)."""
    from dvc.dvcfile import PROJECT_FILE
    from dvc.repo import Repo, lock_repo
    from dvc.repo.reproduce import collect_stages, get_active_graph, plan_repro
    from dvc.stage import PipelineStage

    # Opening a repository may write .dvc/.gitignore (on first use); DVC's commands stage
    # it on the way out when core.autostage is on, and so does this, as `dvc repro` would.
    with Repo(str(root)) as repo, lock_repo(repo), repo.scm_context():
        stages = collect_stages(repo, list(targets) or [PROJECT_FILE])
        graph = get_active_graph(repo.index.graph)
        steps = plan_repro(graph, stages)
        in_plan = set(steps)
        upstream = {s.addressing: frozenset(u.addressing for u in graph.successors(s) if u in in_plan) for s in steps}
        changed = frozenset(s.addressing for s in steps if s.status())
        lock_entries: dict[Path, list[str]] = {}
        for s in steps:
            if isinstance(s, PipelineStage):
                lockfile = Path(os.path.splitext(s.dvcfile.path)[0] + ".lock")
                lock_entries.setdefault(lockfile, []).append(s.name)
    return Plan(tuple(s.addressing for s in steps), upstream, changed,
                {path: tuple(names) for path, names in lock_entries.items()})


def _default_interrupt() -> None:
    """In the stage's process, before exec: SIGINT back to its default action.

    A shell starts background jobs with SIGINT ignored, and the ignoring is inherited
    through exec (``make repro &``, a CI runner). The stage's command would then outlive
    :meth:`DvcStageJob.stop`'s SIGINT and DVC be killed by the SIGTERM after it, leaving
    its locks behind.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class DvcStageJob:
    """``dvc --wait-for-lock repro --single-item <stage>`` in its own process group, its
    output captured in a file (not a pipe, which a quiet parent would let fill up)."""

    def __init__(self, stage: str, root: Path, log_dir: Path, env: Mapping[str, str]):
        self._log = open(log_dir / (re.sub(r"[^\w.@-]", "_", stage) + ".log"), "w+", encoding="utf-8")
        self._proc = subprocess.Popen(
            [_dvc(), "--wait-for-lock", "repro", "--single-item", stage],
            cwd=root, stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT,
            env=dict(env), start_new_session=True, preexec_fn=_default_interrupt,
        )

    def poll(self) -> int | None:
        return self._proc.poll()

    def output(self) -> str:
        self._log.flush()
        self._log.seek(0)
        text = self._log.read()
        self._log.close()
        return text

    def stop(self) -> None:
        # SIGINT first: DVC ignores it while the command runs, the command stops (as on
        # Ctrl-C), and DVC then exits cleanly, releasing its locks.
        for sig, wait_s in ((signal.SIGINT, 60), (signal.SIGTERM, 10), (signal.SIGKILL, 10)):
            if self._proc.poll() is not None:
                break
            try:
                os.killpg(self._proc.pid, sig)
                self._proc.wait(wait_s)
            except ProcessLookupError:
                break
            except subprocess.TimeoutExpired:
                continue
        try:  # anything the stage left behind in its group
            os.killpg(self._proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self._log.close()


def serial_lock_order(current: Sequence[str], before: Sequence[str], serial: Sequence[str]) -> list[str]:
    """Entry order a serial repro leaves: entries that existed before it stay in place
    (DVC updates them where they are), new ones follow in the order DVC ran them."""
    present = set(current)
    kept = [name for name in before if name in present]
    new = [name for name in serial if name in present and name not in set(kept)]
    other = [name for name in current if name not in set(kept) | set(new)]
    return kept + new + other


def lock_entry_names(lockfile: Path) -> list[str]:
    """The stage entries of a ``dvc.lock``, in file order (none if there is no file)."""
    import yaml

    if not lockfile.exists():
        return []
    return list((yaml.safe_load(lockfile.read_text(encoding="utf-8")) or {}).get("stages") or {})


def restore_serial_order(root: Path, plan: Plan, before: Mapping[Path, Sequence[str]]) -> list[Path]:
    """Reorder each lock file's entries as a serial repro leaves them; returns those rewritten.

    The file is rewritten by DVC's own YAML round trip (``modify_yaml``, as DVC writes it),
    under the repository lock, and restaged if ``core.autostage`` is on."""
    todo = {}
    for lockfile, serial in plan.lock_entries.items():
        current = lock_entry_names(lockfile)
        wanted = serial_lock_order(current, before.get(lockfile, ()), serial)
        if wanted != current:
            todo[lockfile] = wanted
    if not todo:
        return []
    from dvc.repo import Repo, lock_repo
    from dvc.utils.serialize import modify_yaml

    with Repo(str(root)) as repo, lock_repo(repo), repo.scm_context(quiet=True):
        for lockfile, wanted in todo.items():
            with modify_yaml(str(lockfile)) as data:
                for name in wanted:
                    data["stages"].move_to_end(name)
            repo.scm_context.track_file(os.path.relpath(lockfile))  # as DVC names it: from the cwd
    return sorted(todo)


def prune_stale_entries(root: Path) -> dict[Path, list[str]]:
    """Drop the entries of every lock file whose stages its ``dvc.yaml`` no longer defines;
    returns the names dropped per lock file (rewritten as DVC writes it, under the repository
    lock, restaged if ``core.autostage`` is on)."""
    from dvc.repo import Repo, lock_repo
    from dvc.stage import PipelineStage
    from dvc.utils.serialize import modify_yaml

    with Repo(str(root)) as repo, lock_repo(repo), repo.scm_context(quiet=True):
        defined: dict[Path, set[str]] = {}
        for s in repo.index.stages:
            if isinstance(s, PipelineStage):
                defined.setdefault(Path(os.path.splitext(s.dvcfile.path)[0] + ".lock"), set()).add(s.name)
        dropped = {}
        for lockfile, names in defined.items():
            stale = [name for name in lock_entry_names(lockfile) if name not in names]
            if stale:
                with modify_yaml(str(lockfile)) as data:
                    for name in stale:
                        del data["stages"][name]
                repo.scm_context.track_file(os.path.relpath(lockfile))
                dropped[lockfile] = stale
    return dropped


def parallel_repro(root: Path, targets: Sequence[str], jobs: int, *, lock_timeout_s: float = 600.0,
                   log: Callable[[str], None] = print, prune_lock: bool = False) -> Outcome:
    """Plan, run ``jobs`` stages at a time, put the lock file back in serial order (and, with
    ``prune_lock``, drop the entries of stages no ``dvc.yaml`` defines)."""
    root = Path(root).resolve()
    env = stage_env()
    start_s = time.perf_counter()
    plan = retry_on_lock("planning", lambda: plan_pipeline(root, targets), lock_timeout_s=lock_timeout_s, log=log)
    before = {lockfile: lock_entry_names(lockfile) for lockfile in plan.lock_entries}
    log(f"{len(plan.order)} stages, {len(plan.changed)} changed, up to {jobs} at once "
        f"(planned in {time.perf_counter() - start_s:.1f} s)")
    with tempfile.TemporaryDirectory(prefix="parallel_repro_") as logs:
        try:
            outcome = run_plan(plan, jobs, lambda stage: DvcStageJob(stage, root, Path(logs), env),
                               log=log, lock_timeout_s=lock_timeout_s)
        finally:
            for lockfile in retry_on_lock("dvc.lock", lambda: restore_serial_order(root, plan, before),
                                          lock_timeout_s=lock_timeout_s, log=log):
                log(f"{os.path.relpath(lockfile, root)}: entries put back in serial order")
    if prune_lock:
        for lockfile, stale in retry_on_lock("dvc.lock", lambda: prune_stale_entries(root),
                                             lock_timeout_s=lock_timeout_s, log=log).items():
            log(f"{os.path.relpath(lockfile, root)}: dropped {len(stale)} entries of stages no longer defined "
                f"({', '.join(stale)})")
    log(f"{len(outcome.ran)} stages run, {len(outcome.up_to_date)} up to date, "
        f"{outcome.retries} lock retries, {time.perf_counter() - start_s:.1f} s")
    return outcome


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("targets", nargs="*", help="stages or dvc.yaml files, as for `dvc repro` (default: dvc.yaml)")
    parser.add_argument("-j", "--jobs", type=int, default=default_jobs(),
                        help="stages at once (default: os.cpu_count() = %(default)s); 1 runs plain `dvc repro`")
    parser.add_argument("--lock-timeout", type=float, default=600.0, metavar="S",
                        help="fail a stage whose DVC process found a lock busy for this long (default: %(default)s s)")
    parser.add_argument("--prune-lock", action="store_true",
                        help="after a successful run, drop lock entries of stages no dvc.yaml defines any more")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    if args.jobs == 1 and not args.prune_lock:
        return subprocess.call([_dvc(), "repro", *args.targets], env=stage_env())
    from dvc.exceptions import DvcException

    try:
        parallel_repro(Path.cwd(), args.targets, args.jobs, lock_timeout_s=args.lock_timeout,
                       log=lambda line: print(line, flush=True), prune_lock=args.prune_lock)
    except StageFailed as exc:
        sys.stderr.write(exc.output if exc.output.endswith("\n") or not exc.output else exc.output + "\n")
        print(f"movgrasp parallel_repro: error: {exc}; the other stages were stopped", file=sys.stderr)
        return EXIT_STAGE_FAILED
    except DvcException as exc:
        print(f"movgrasp parallel_repro: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("movgrasp parallel_repro: interrupted; the running stages were stopped", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
