"""Time `dough --help` of this checkout against a bare typer app's `--help` and a pinned commit's.

    .venv/bin/python scripts/bench_startup.py [--against build/bench/ef4e07e] [--rounds 7]

Each run is a fresh Python process started the way the console script starts it (this checkout
through `dough_cli.cli.entry`, which pins the CPU kernels first; the baseline through the entry its
pyproject names), wall time from start to exit. The three commands alternate within a round, so all
see the same load on a shared machine; the result is each one's median over the rounds. The bare
app has two commands with one option each: what any typer program pays before it does anything.
Prints the medians and the ratios; this checkout's `dough --help` should stay within LIMIT of the
bare app's. Not a test: timings depend on the machine.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 3.0  # `dough --help` may take at most this many times a bare typer app's `--help`

BARE_APP = """
import typer

app = typer.Typer(add_completion=False)


@app.command()
def first(count: int = 1) -> None:
    "A command."


@app.command()
def second(name: str = "x") -> None:
    "Another."


app()
"""


def wall_s(argv: list[str], tree: Path | None) -> float:
    """Seconds from starting `argv` to its exit, with `tree` (if given) first on the module path."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
    start = time.perf_counter()
    subprocess.run(argv, env=env, cwd=tree or ROOT, check=True, stdout=subprocess.DEVNULL, timeout=120)
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", type=Path, default=ROOT / "build" / "bench" / "ef4e07e",
                        help="the baseline's worktree (make bench makes it)")  # fmt: skip
    parser.add_argument("--rounds", type=int, default=7, help="runs of each command")
    args = parser.parse_args()
    python = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        bare = Path(tmp) / "bare.py"
        bare.write_text(BARE_APP)
        commands = {
            "dough --help": ([python, "-c", "from dough_cli.cli.entry import main; main()", "--help"], ROOT),
            "bare typer --help": ([python, str(bare), "--help"], None),
        }
        if (args.against / "dough_cli").is_dir():
            commands["baseline dough --help"] = (
                [python, "-c", "from dough_cli.cli.app import main; main()", "--help"], args.against.resolve()
            )  # fmt: skip
        for argv, tree in commands.values():  # warm the file cache and the bytecode of each side
            wall_s(argv, tree)
        times: dict[str, list[float]] = {name: [] for name in commands}
        for _ in range(args.rounds):
            for name, (argv, tree) in commands.items():
                times[name].append(wall_s(argv, tree))
    median = {name: statistics.median(values) for name, values in times.items()}
    print(f"start-up, median of {args.rounds} runs (s):")
    for name, value in median.items():
        print(f"  {name:24s} {value:6.3f}")
    ratio = median["dough --help"] / median["bare typer --help"]
    verdict = "within" if ratio <= LIMIT else "over"
    print(f"  dough --help / bare typer --help: {ratio:.2f}x ({verdict} the {LIMIT:g}x limit)")
    if "baseline dough --help" in median:
        print(f"  dough --help / baseline's: {median['dough --help'] / median['baseline dough --help']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
