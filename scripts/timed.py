"""Run one step of `make figures` and append how long it took to results/timings.csv (or to the file
the environment variable TIMINGS_FILE names).

    python scripts/timed.py STEP -- COMMAND [ARGS...]

Columns: step, wall_s, cpu_s (user + system of the command and its children), exit code, the
host's core count, and peak_rss_mb: the resident memory of the largest single process the step ran
(the kernel's ru_maxrss over the command and every descendant it waited for; a step's processes that
ran side by side are not added up). `make figures` wraps every step in it, so the timings of the
last run live in one generated file instead of in prose. Steps run in parallel append whole lines,
which O_APPEND writes keep apart.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
from pathlib import Path

TIMINGS = Path(os.environ.get("TIMINGS_FILE", "results/timings.csv"))
HEADER = "step,wall_s,cpu_s,exit_code,cores,peak_rss_mb\n"


def main(argv: list[str]) -> int:
    if len(argv) < 3 or argv[1] != "--":
        print("usage: timed.py STEP -- COMMAND [ARGS...]", file=sys.stderr)
        return 2
    step, command = argv[0], argv[2:]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    code = subprocess.call(command)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    peak_mb = after.ru_maxrss / 1024  # Linux gives kibibytes
    TIMINGS.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(TIMINGS, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        if os.fstat(fd).st_size == 0:
            os.write(fd, HEADER.encode())
        os.write(fd, f"{step},{wall:.1f},{cpu:.1f},{code},{os.cpu_count()},{peak_mb:.0f}\n".encode())
    finally:
        os.close(fd)
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
