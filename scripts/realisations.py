"""How much of each claim is the data set: the paper's claims again on other random explorations.

    .venv/bin/python scripts/realisations.py [--data-sets 4 | --seeds 1 2 3] [--work build/realisations]
                                             [--executor process|serial|ray [--address ADDR]]

`make figures` draws one random exploration per dough (`dough collect` seed 0), trains one model on
each, and every model-based trial inherits those two data sets. Here each seed collects doughs A
and C again with `dough collect --seed SEED` (everything else as `make figures`: 600 rolls, the same
restart rule), trains both models, reuses the committed palpations (data/calibration), and runs
fig2_planners, fig3a_fixed_vs_iterative and fig3b_stiffness_init with their own trial seeds, so
that only the data differ. Column 0 is the committed results/. Prints one markdown table: every
claim of results/REPORT.md, overall and per dough, per seed, and writes the same numbers for the
other seeds to results/spread/claims.csv (`--write`), which `dough report` shows beside the
committed data set ("Spread over data sets"); `make spread` runs both, from an empty work folder.
`--data-sets N` is the committed data set and seeds 1 to N - 1. The experiments of each seed run on
`--executor` (`ray` with `--address`: a Ray cluster, docs/commands.md); the collects and the
training run here, one seed after another. About 4.5 minutes per seed on 2 cores; a seed whose
results are complete in the work folder is read back, not run again.
"""

from __future__ import annotations

from dough_cli.cpu import pin_kernels

pin_kernels()  # before numpy loads: the same kernels as the `dough` command (dough_cli/cpu.py)

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

from dough_cli.config.paper import load_paper
from dough_cli.experiments.report import paper_claims
from dough_cli.experiments.spread import OVERALL, claim_values, format_value, write_spread

ROOT = Path(__file__).resolve().parents[1]
CLAIMS = paper_claims(load_paper(ROOT / "configs"))
EXPERIMENTS = ("fig2_planners", "fig3a_fixed_vs_iterative", "fig3b_stiffness_init")
DOUGH_CLI = Path(sys.executable).parent / "dough"


# s one command of a data set may take: the experiments of one data set take minutes on 2 cores
COMMAND_TIMEOUT = 6 * 3600


def _dough(*args: str) -> None:
    try:
        subprocess.run(
            [str(DOUGH_CLI), *args], check=True, cwd=ROOT, stdout=subprocess.DEVNULL, timeout=COMMAND_TIMEOUT
        )
    except subprocess.TimeoutExpired:
        raise SystemExit(f"error: dough {' '.join(args)} took over {COMMAND_TIMEOUT} s") from None


def realise(seed: int, work: Path, executor: str, address: str | None = None) -> Path:
    """Collect, train and run every experiment for one collect seed; the results folder."""
    data, results = work / f"seed{seed}" / "data", work / f"seed{seed}" / "results"
    if not (data / "calibration").is_dir():
        shutil.copytree(ROOT / "data" / "calibration", data / "calibration")
    for dough in ("A", "C"):
        if not (data / "models" / f"{dough}.json").is_file():
            session = data / "sim" / dough / f"{dough}-paper"
            if session.exists():  # an interrupted collect: start the session again
                shutil.rmtree(session)
            _dough(
                "collect",
                "--dough",
                dough,
                "--seed",
                str(seed),
                "--session",
                f"{dough}-paper",
                "--data",
                str(data),
            )
            _dough("train", "--dough", dough, "--data", str(data))
    where = ["--address", address] if address else []
    _dough("compare", *EXPERIMENTS, "--executor", executor, *where, "--data", str(data), "--results",
           str(results))  # fmt: skip
    return results


def claim_rows(values: list[tuple[str, str, float, str]]) -> dict[str, str]:
    """The table's cells for one data set: each claim, overall and per dough, as the report prints it
    (percent fewer steps, positive = the paper's direction for every claim; Powell's goals)."""
    return {
        text if dough == OVERALL else f"{text}, dough {dough}": format_value(value, unit)
        for text, dough, value, unit in values
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sets = parser.add_mutually_exclusive_group()
    sets.add_argument("--seeds", type=int, nargs="+", help="collect seeds of the other data sets")
    sets.add_argument("--data-sets", type=int, default=4, help="data sets in all: the committed one "
                      "and seeds 1 to N - 1 (default 4)")  # fmt: skip
    parser.add_argument("--work", type=Path, default=ROOT / "build" / "realisations")
    parser.add_argument("--executor", default="process", choices=("serial", "process", "ray"))
    parser.add_argument("--address", help="with --executor ray: the cluster (default: a local one)")
    parser.add_argument(
        "--write",
        type=Path,
        default=ROOT / "results" / "spread",
        help="where claims.csv goes (default results/spread)",
    )
    args = parser.parse_args(argv)
    if args.seeds is None:
        if args.data_sets < 2:
            parser.error("--data-sets counts the committed data set too: give 2 or more")
        args.seeds = list(range(1, args.data_sets))
    if args.address and args.executor != "ray":
        parser.error("--address goes with --executor ray")
    if 0 in args.seeds:
        parser.error("seed 0 is the committed data set (column 0); pick other seeds")
    values = {0: claim_values(ROOT / "results", CLAIMS)}
    for seed in args.seeds:
        print(f"seed {seed}: collecting, training, running the experiments ...", file=sys.stderr, flush=True)
        values[seed] = claim_values(realise(seed, args.work, args.executor, args.address), CLAIMS)
    others = {seed: v for seed, v in values.items() if seed != 0}
    print(f"wrote {write_spread(args.write, others)}", file=sys.stderr)
    columns = {seed: claim_rows(v) for seed, v in values.items()}
    seeds = list(columns)
    print("| claim (collect seed) | " + " | ".join(str(s) for s in seeds) + " |")
    print("|---|" + "---|" * len(seeds))
    for name in columns[0]:
        print(f"| {name} | " + " | ".join(columns[s].get(name, "") for s in seeds) + " |")


if __name__ == "__main__":
    main()
