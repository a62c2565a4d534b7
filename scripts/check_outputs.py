"""Compare a regenerated tree (`make check`: `make figures` into build/check) with the committed one.

    python scripts/check_outputs.py --made build/check --committed .

Every file under MADE/data and MADE/results is compared with the same path under COMMITTED, and every
committed file in a folder the regeneration made is looked for in MADE. Prints one line per file that
differs (or is missing on one side) and exits 1 if any does; 0 and one summary line otherwise.

What may differ and is ignored: the wall-clock columns of results CSVs (`*plan_time*`), the whole of
timings.csv, the fit and prediction times a model's report records (TIMING), the provenance keys of
every manifest (git commit and dirty flag, creation time, host, platform, Python, command line, the
source digest `code_sha256`), the regeneration's own folder in the paths a file records, and the
lock files. Frames are compared by their arrays (a .npz zip stores the time it was written).
"""

from __future__ import annotations

from dough_cli.cpu import pin_kernels

pin_kernels()

import argparse
import csv
import io
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

PROVENANCE = {"git_commit", "git_dirty", "created_utc", "host", "platform", "python", "argv", "code_sha256"}
TIMING = {"fit_time_s", "predict_ms_per_1000_batch", "predict_ms_per_1000_single"}  # dough train's clock
IGNORED = {"timings.csv", ".lock"}


def _without_provenance(value: Any, root: str) -> Any:
    """`value` without its provenance and TIMING keys, and with the regeneration's folder (`root/`)
    taken out of the paths it records (a model's report names the file it was written to)."""
    if isinstance(value, dict):
        return {k: _without_provenance(v, root) for k, v in value.items() if k not in PROVENANCE | TIMING}
    if isinstance(value, list):
        return [_without_provenance(v, root) for v in value]
    return value.replace(root, "") if isinstance(value, str) and root else value


def _csv(path: Path) -> list[list[str]]:
    """The rows of a CSV with every wall-clock column (a name holding `plan_time`) blanked."""
    rows = list(csv.reader(io.StringIO(path.read_text(encoding="utf-8"))))
    if not rows:
        return []
    blank = {i for i, name in enumerate(rows[0]) if "plan_time" in name}
    return [rows[0], *([("" if i in blank else v) for i, v in enumerate(r)] for r in rows[1:])]


def _npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {name: z[name] for name in z.files}


def same(made: Path, committed: Path, root: str = "") -> bool:
    """Whether two files agree in everything but what the module docstring lists; `root` is the
    regeneration's folder as the made files' paths name it."""
    suffix = made.suffix
    if suffix == ".csv":
        return _csv(made) == _csv(committed)
    if suffix == ".json":
        return _without_provenance(json.loads(made.read_text()), root) == _without_provenance(
            json.loads(committed.read_text()), ""
        )
    if suffix == ".npz":
        a, b = _npz(made), _npz(committed)
        return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    return made.read_bytes() == committed.read_bytes()


def differences(made_root: Path, committed_root: Path) -> tuple[list[str], int]:
    """(one line per differing or missing file, how many files were compared)."""
    lines, compared, folders = [], 0, set()
    for top in ("data", "results"):
        for made in sorted((made_root / top).rglob("*")):
            if not made.is_file() or made.name in IGNORED:
                continue
            relative = made.relative_to(made_root)
            folders.add(relative.parent)
            committed = committed_root / relative
            compared += 1
            if not committed.is_file():
                lines.append(f"{relative}: made, but not in the committed tree")
            elif not same(made, committed, f"{made_root.as_posix()}/"):
                lines.append(f"{relative}: differs")
    for folder in sorted(folders):
        for committed in sorted((committed_root / folder).glob("*")):
            relative = committed.relative_to(committed_root)
            if committed.is_file() and committed.name not in IGNORED and not (made_root / relative).is_file():
                lines.append(f"{relative}: committed, but not made again")
    return lines, compared


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--made", type=Path, required=True, help="the regenerated tree (build/check)")
    parser.add_argument("--committed", type=Path, default=Path("."), help="the checkout to compare with")
    args = parser.parse_args(argv)
    lines, compared = differences(args.made, args.committed)
    for line in lines:
        print(line)
    if lines:
        print(f"{compared} files made again; {len(lines)} lines above")
    else:
        print(f"{compared} files made again, each as committed (but for wall-clock columns and provenance)")
    return 1 if lines else 0


if __name__ == "__main__":
    sys.exit(main())
