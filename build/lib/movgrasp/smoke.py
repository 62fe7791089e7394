"""Run the whole DVC pipeline on the small config in a scratch copy of the repository.

``make smoke`` (and the slow pipeline test) copies the working tree to
``.smoke/repo``, composes ``params.yaml`` with ``experiment=ci``, and runs a real
``dvc repro`` there, so the repository's own outputs are never touched::

    python -m movgrasp.smoke [--dest .smoke/repo] [--jobs N]

``--jobs N`` (N > 1) runs it with :mod:`movgrasp.parallel_repro`, N stages at once.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

#: Paths copied into the scratch repository (everything the pipeline runs from).
COPY = ("conf", "src", "dvc.yaml", "params.yaml", "pyproject.toml", ".dvc/config", ".dvcignore")


def _run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=cwd, check=True, text=True, capture_output=True)


def make_scratch_repo(source: Path, dest: Path, overrides: list[str]) -> Path:
    """Copy the pipeline's files to ``dest``, initialise git and DVC, compose params."""
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    for name in COPY:
        src = source / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        elif src.exists():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    (dest / ".gitignore").write_text("/data/\n/models/\n/results/\n/sweeps/\n/outputs/\n")
    _run(["git", "init", "-q"], dest)
    _run(["git", "config", "user.email", "smoke@localhost"], dest)
    _run(["git", "config", "user.name", "smoke"], dest)
    _run([sys.executable, "-m", "movgrasp.compose", *overrides], dest)
    _run(["git", "add", "-A"], dest)
    _run(["git", "commit", "-qm", "scratch"], dest)
    return dest


def repro(repo: Path, *args: str, jobs: int = 1) -> tuple[float, str]:
    """``dvc repro`` in ``repo`` (``jobs`` > 1: ``python -m movgrasp.parallel_repro --jobs
    <jobs>``); returns (seconds, combined output)."""
    if jobs > 1:
        cmd = [sys.executable, "-m", "movgrasp.parallel_repro", "--jobs", str(jobs), *args]
    else:
        cmd = [str(Path(sys.executable).with_name("dvc")), "repro", *args]
    # dvc.yaml's commands call `python`: this interpreter's (the venv's), not the first on PATH.
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=repo, text=True, capture_output=True, env=env)
    elapsed = time.perf_counter() - start
    if proc.returncode != 0:
        how = "movgrasp.parallel_repro" if jobs > 1 else "dvc repro"
        raise RuntimeError(f"{how} failed in {repo}:\n{proc.stdout}\n{proc.stderr}")
    return elapsed, proc.stdout + proc.stderr


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dest", default=".smoke/repo")
    parser.add_argument("--jobs", type=int, default=1, help="stages at once (default 1: plain `dvc repro`)")
    parser.add_argument("overrides", nargs="*", default=["experiment=ci"])
    args = parser.parse_args(argv)
    repo = make_scratch_repo(Path.cwd(), Path(args.dest), args.overrides)
    seconds, output = repro(repo, jobs=args.jobs)
    print(output)
    how = f"parallel repro ({args.jobs} jobs)" if args.jobs > 1 else "dvc repro"
    print(f"{how} on {' '.join(args.overrides)} in {repo}: {seconds:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
