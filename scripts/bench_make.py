"""Time `make spread`'s work for one data set and `make models` in this tree against another
commit's, on the same venv, one tree after the other.

    .venv/bin/python scripts/bench_make.py --against TREE [--targets spread models]

- spread: `make spread` runs the tree's `scripts/realisations.py` once a data set (collect doughs A
  and C again with another seed, train both models, run fig2_planners, fig3a and fig3b), so one data
  set is timed: `--seeds 1`, its work folder and claims in a scratch folder.
- models: the tree's own `make models` recipe (train the zoo and the learning curve's models, `dough
  compare models learning_curve`, `dough report`), run by make in a scratch copy of the tree's
  Makefile, configs/, data/ and results/ as `make figures` leaves them (its A.json and C.json, no
  zoo and no trials of it), so that neither checkout changes and neither reads finished work back.

Each tree's package comes first on PYTHONPATH, and its `dough` is a script in the scratch folder
(build/bench/make/) that calls the entry point the tree's pyproject.toml names. Before the clock
starts, the warm-up commands of the tree's own `make install` load (or compile) its kernels. Prints
the wall-clock and CPU seconds of each target per tree and the ratios this tree / TREE (of the
time: below 1 is faster). This tree runs first, then TREE, each once: about 25 minutes on 2 cores.
Not a test: timings depend on the machine.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRATCH = ROOT / "build" / "bench" / "make"
TARGETS = ("spread", "models")
TIMEOUT = 3600  # s one target of one tree may take
STOP_GRACE = 30  # s a stopped command has to end before it is killed
NEEDED = ("dough_cli", "Makefile", "pyproject.toml", "configs", "data", "results", "scripts/realisations.py")
FIGURE_MODELS = {f"{dough}{end}" for dough in "AC" for end in (".json", ".report.json")}
# The tree's realisations.py, its `dough` replaced by the scratch folder's (argv: script, dough, args...).
SPREAD = (
    "import importlib.util, sys\n"
    "from pathlib import Path\n"
    "spec = importlib.util.spec_from_file_location('realisations', sys.argv[1])\n"
    "module = importlib.util.module_from_spec(spec)\n"
    "spec.loader.exec_module(module)\n"
    "module.DOUGH_CLI = Path(sys.argv[2])\n"
    "module.main(sys.argv[3:])\n"
)


def dough_script(tree: Path, folder: Path) -> Path:
    """A `dough` in `folder` that runs the entry point of `tree`'s pyproject.toml on this venv."""
    entry = (
        tomllib.loads((tree / "pyproject.toml").read_text())
        .get("project", {})
        .get("scripts", {})
        .get("dough")
    )
    if entry is None:
        sys.exit(f"bench_make: {tree}/pyproject.toml names no `dough` script under [project.scripts]")
    module, func = entry.split(":")
    path = folder / "bin" / "dough"
    path.parent.mkdir(parents=True, exist_ok=True)
    # The guard, as pip's console scripts have it: the process pool's spawned workers import the
    # parent's main module, and without it each would run the command again.
    path.write_text(
        f"#!{sys.executable}\nimport sys\nfrom {module} import {func}\n\n"
        f"if __name__ == '__main__':\n    sys.exit({func}())\n"
    )
    path.chmod(0o755)
    return path


def stop_group(proc: subprocess.Popen) -> None:
    """End `proc` and its process group: SIGTERM, then SIGKILL after STOP_GRACE seconds."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=STOP_GRACE)
            return
        except subprocess.TimeoutExpired:
            continue


def run(name: str, cmd: list[str], env: dict[str, str], cwd: Path, log: Path, timeout: float) -> None:
    """Run `cmd` (output to `log`) in a process group of its own, so that a timeout or Ctrl-C also
    ends the commands and pool workers it started; a failure is one line naming `name` and `log`."""
    with log.open("w") as out:
        proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=out, stderr=out, start_new_session=True)
        try:
            code = proc.wait(timeout=timeout)
        except (subprocess.TimeoutExpired, KeyboardInterrupt) as stop:
            stop_group(proc)
            why = (
                f"ran past {timeout:.0f} s"
                if isinstance(stop, subprocess.TimeoutExpired)
                else "was interrupted"
            )
            sys.exit(f"bench_make: {name} {why}; its output is in {log}")
    if code:
        sys.exit(f"bench_make: {name} failed (exit {code}); its output is in {log}")


def warm_up(tree: Path, env: dict[str, str], folder: Path) -> None:
    """Run the kernel warm-ups of the tree's `make install` (its `$(BIN)/python -c '...warm_up()'`)."""
    for i, code in enumerate(
        re.findall(r"\$\(BIN\)/python -c '([^']*warm_up\(\)[^']*)'", (tree / "Makefile").read_text())
    ):
        run(
            f"the warm-up of {tree}",
            [sys.executable, "-c", code],
            env,
            tree,
            folder / f"warm-up-{i}.log",
            600,
        )


def timed(name: str, cmd: list[str], env: dict[str, str], cwd: Path, log: Path) -> tuple[float, float]:
    """Run `cmd`, the target `name`; its wall-clock and CPU seconds, children included."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    run(name, cmd, env, cwd, log, TIMEOUT)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def run_tree(tree: Path, label: str, targets: tuple[str, ...]) -> dict[str, tuple[float, float]]:
    """Time each target in `tree`, in a fresh scratch folder of its own."""
    folder = SCRATCH / label
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    from dough_cli.cpu import pinned_variables

    # Without make's own variables: a `make bench DATA=...` must not reach the inner `make models`.
    inherited = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    env = {**inherited, **pinned_variables(), "PYTHONPATH": str(tree)}
    dough = dough_script(tree, folder)
    warm_up(tree, env, folder)
    times = {}
    if "spread" in targets:
        print(f"{label}: make spread, one data set ...", file=sys.stderr, flush=True)
        args = ["--seeds", "1", "--executor", "process", "--work", str(folder / "work"),
                "--write", str(folder / "spread")]  # fmt: skip
        cmd = [sys.executable, "-c", SPREAD, str(tree / "scripts" / "realisations.py"), str(dough), *args]
        times["spread"] = timed(f"make spread in {tree}", cmd, env, tree, folder / "spread.log")
    if "models" in targets:
        print(f"{label}: make models ...", file=sys.stderr, flush=True)
        copy = folder / "tree"
        copy.mkdir()
        shutil.copy2(tree / "Makefile", copy / "Makefile")
        for part in ("configs", "data", "results"):
            shutil.copytree(tree / part, copy / part)
        # From what `make figures` leaves: its two models, no zoo, no trials of the zoo (a recipe
        # that keeps finished trials would read them back instead of running them).
        for path in (copy / "data" / "models").iterdir():
            if path.name not in FIGURE_MODELS:
                shutil.rmtree(path) if path.is_dir() else path.unlink()
        for part in ("models", "learning_curve"):
            shutil.rmtree(copy / "results" / part, ignore_errors=True)
        venv = Path(sys.prefix)
        # -o: the venv is this one, installed already; make must not install the tree into it.
        cmd = ["make", "--no-print-directory", "-o", str(venv / ".installed"), "models", f"VENV={venv}",
               f"DOUGH={dough}", "EXECUTOR=process"]  # fmt: skip
        times["models"] = timed(f"make models of {tree}", cmd, env, copy, folder / "models.log")
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", type=Path, required=True, help="a checkout of the commit to compare")
    parser.add_argument("--targets", nargs="+", choices=TARGETS, default=list(TARGETS))
    args = parser.parse_args()
    against = args.against.resolve()
    for tree in (ROOT, against):
        missing = [p for p in NEEDED if not (tree / p).exists()]
        if missing:
            sys.exit(
                f"bench_make: {tree} has no {', '.join(missing)}; give a checkout of the commit to compare"
            )
    if shutil.which("make") is None:
        sys.exit("bench_make: make is not on PATH; install it (apt install make)")
    targets = tuple(args.targets)
    ours = run_tree(ROOT, "this-tree", targets)
    theirs = run_tree(against, against.name, targets)
    print(f"make targets, one tree after the other (wall-clock and CPU seconds); against {args.against}")
    print(f"{'target':<24}{'this tree':>11}{'CPU':>9}{args.against.name:>11}{'CPU':>9}{'ratio':>8}")
    for target in targets:
        (wall, cpu), (wall_b, cpu_b) = ours[target], theirs[target]
        name = "spread (one data set)" if target == "spread" else target
        print(f"{name:<24}{wall:>11.0f}{cpu:>9.0f}{wall_b:>11.0f}{cpu_b:>9.0f}{wall / wall_b:>7.2f}x")


if __name__ == "__main__":
    main()
