"""Run the hardware tests again and again beside CPU-bound busy processes (issue 16, item 5).

    python tests/hardware/stress_under_load.py --runs 20 --busy 2

Each run is one ``pytest -q tests/hardware`` in a fresh process; the busy processes
(``while True: pass``) start before the first run and are ended, by their own ids, when the
last one is done (also on Ctrl-C and SIGTERM). Prints one line per run (outcome, wall time,
load average) and a summary; exit status 0 only when every run passed.
"""

from __future__ import annotations

import argparse
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def load_average() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--busy", type=int, default=2, help="CPU-bound busy processes beside the tests")
    parser.add_argument("paths", nargs="*", default=["tests/hardware"])
    args = parser.parse_args(argv)

    # SIGTERM unwinds like Ctrl-C, so the busy processes are ended either way.
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.busy)]
    results = []
    start = time.monotonic()
    try:
        time.sleep(2.0)  # let the busy processes reach full speed
        for k in range(1, args.runs + 1):
            t0 = time.monotonic()
            proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args.paths],
                                  cwd=ROOT, capture_output=True, text=True)
            wall = time.monotonic() - t0
            summary = (proc.stdout.strip().splitlines() or ["(no output)"])[-1]
            failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", proc.stdout, flags=re.M)
            results.append((proc.returncode, failed))
            print(f"run {k:2d}/{args.runs}: {'pass' if proc.returncode == 0 else 'FAIL'} {wall:5.1f} s, "
                  f"load {load_average()}: {summary}", flush=True)
            for name in failed:
                print(f"    {name}", flush=True)
    finally:
        for p in busy:
            p.kill()
            p.wait()
    passed = sum(1 for rc, _ in results if rc == 0)
    print(f"{passed}/{len(results)} runs passed beside {args.busy} busy processes in "
          f"{time.monotonic() - start:.0f} s; load average at the end {load_average()}")
    return 0 if passed == len(results) == args.runs else 1


if __name__ == "__main__":
    sys.exit(main())
