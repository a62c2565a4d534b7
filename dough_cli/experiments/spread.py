"""How much of each claim is the data set: the claims recounted on other random explorations.

Every model-based claim of `make figures` rests on one random exploration per dough (`dough collect`
seed 0). `make spread` (scripts/realisations.py) collects both doughs again with other seeds, trains,
runs the experiments with their own trial seeds, and writes each claim's percentage per seed to
RESULTS/spread/claims.csv. The report then shows, beside the committed data set's bootstrap interval
(which only knows about the trials), the range over data sets.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import pandas as pd

from ..config.experiments import NO_MODEL
from ..errors import DataError
from ..runs import atomic_file, build_manifest, write_json_atomic
from .store import TRIALS_FILE
from .tables import md_header, md_row, read_trials

SPREAD_DIR = "spread"
SPREAD_FILE = "claims.csv"
SPREAD_MANIFEST = "manifest.json"
COLUMNS = ("seed", "claim", "dough", "value", "unit")
OVERALL = "all"  # the dough column of a claim counted over every dough
PERCENT = "%"
POWELL_VS_CEM = "Powell better than CEM on every goal"  # counted in goals, not in percent


def claim_values(results: Path | str, claims) -> list[tuple[str, str, float, str]]:
    """(claim text, dough or OVERALL, value, unit) for every claim whose experiment is in `results`:
    percent fewer steps overall and, where an experiment has several doughs, per dough; and the
    number of goals on which Powell needed fewer steps than CEM (unit "of N goals")."""
    results = Path(results)
    rows = []
    for claim in claims:
        if not (results / claim.experiment / TRIALS_FILE).is_file():
            continue
        trials = read_trials(results / claim.experiment)
        rows.append((claim.text, OVERALL, claim.compare(trials).percent, PERCENT))
        if len(set(trials.dough)) > 1:
            rows += [(claim.text, str(d), c.percent, PERCENT) for d, c in claim.per_dough(trials).items()]
    fig2 = results / "fig2_planners"
    won = powell_wins(read_trials(fig2)) if (fig2 / TRIALS_FILE).is_file() else None
    if won is not None:
        rows.append((POWELL_VS_CEM, OVERALL, float(won[0]), f"of {won[1]} goals"))
    return rows


def powell_wins(trials: pd.DataFrame) -> tuple[int, int] | None:
    """(on how many goals Powell took fewer counted steps on average than CEM, of how many goals),
    or None where `trials` lack either planner."""
    means = trials.groupby(["condition", "goal_in"])["steps_counted"].mean().unstack(0)
    if not {"Powell", "CEM"} <= set(means.columns):
        return None
    return int((means["Powell"] < means["CEM"]).sum()), len(means)


def write_spread(
    out_dir: Path | str, values_by_seed: Mapping[int, list[tuple[str, str, float, str]]], argv=None
) -> Path:
    """Write each collect seed's claims (`claim_values` of its results) to OUT_DIR/claims.csv (long
    format: seed, claim, dough, value, unit) with a manifest of the commit and seeds."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    records = [
        {"seed": seed, "claim": text, "dough": dough, "value": round(value, 6), "unit": unit}
        for seed, values in sorted(values_by_seed.items())
        for text, dough, value, unit in values
    ]
    path = out_dir / SPREAD_FILE
    with atomic_file(path) as fh:
        pd.DataFrame(records, columns=list(COLUMNS)).to_csv(fh, index=False, lineterminator="\n")
    manifest = build_manifest(None, argv)
    manifest["collect_seeds"] = sorted(values_by_seed)
    write_json_atomic(out_dir / SPREAD_MANIFEST, manifest)
    return path


def claim_value(table: pd.DataFrame, seed: int, text: str, dough: str, unit: str) -> float:
    """The value of claim `text` for `dough` on data set `seed` in a claims table: NaN if absent,
    and NaN where it is counted in another unit than `unit`, these results' (goals won of another
    number of goals: the spread was made with other goals, or these results' trials are not all
    run), which would otherwise be read as k of these results' goals."""
    hit = table[(table.seed == seed) & (table.claim == text) & (table.dough == dough)]
    if not len(hit) or hit.unit.iloc[0] != unit:
        return float("nan")
    return float(hit.value.iloc[0])


def read_spread(results: Path | str) -> tuple[pd.DataFrame, dict] | None:
    """The spread table of RESULTS/spread and its manifest, or None where `make spread` has not run;
    a DataError naming the table where it cannot be read or lacks a column."""
    directory = Path(results) / SPREAD_DIR
    path = directory / SPREAD_FILE
    if not path.is_file():
        return None
    remedy = "run `make spread` again"
    try:
        # text as text: a dough named "1" must not be read as the number 1, which no lookup finds
        table = pd.read_csv(path, keep_default_na=False, dtype={"claim": str, "dough": str, "unit": str})
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: not a spread table ({exc}); {remedy}") from exc
    missing = set(COLUMNS) - set(table.columns)
    if missing:
        raise DataError(f"{path}: missing column(s) {sorted(missing)}; {remedy}")
    try:
        manifest = json.loads((directory / SPREAD_MANIFEST).read_text())
    except (OSError, ValueError):
        manifest = {}
    return table, manifest


def format_value(value: float, unit: str) -> str:
    """A claim's value as the report prints it: "+12.3 %", or "4 of 5 goals"; "" for a missing one."""
    if value != value:
        return ""
    return f"{value:+.1f} %" if unit == PERCENT else f"{value:g} {unit}"


def uses_model(trials: pd.DataFrame, better: str, baseline: str) -> bool:
    """Whether either condition of a claim plans with a learned model (so the data set matters)."""
    pair = trials[trials.condition.isin([better, baseline])]
    return bool((pair["model_init"].astype(str) != NO_MODEL).any())


def spread_section(results: Path | str, claims) -> list[str]:
    """Markdown lines: each claim on the committed data set (RESULTS, collect seed 0) and on every
    seed of RESULTS/spread, their range, and on how many data sets it holds as the paper has it (the
    paper's sign; Powell better than CEM: on every goal)."""
    found = read_spread(results)
    if found is None:
        return []
    table, manifest = found
    current = claim_values(results, claims)
    seeds = sorted(int(s) for s in table.seed.unique())
    paper = {c.text: c.paper_percent for c in claims}
    folders = {c.experiment: Path(results) / c.experiment for c in claims}  # claims share experiments
    trials = {e: read_trials(d) for e, d in folders.items() if (d / TRIALS_FILE).is_file()}
    ran = [c for c in claims if c.experiment in trials]
    model_free = {c.text for c in ran if not uses_model(trials[c.experiment], c.better, c.baseline)}
    lines = [
        "## Spread over data sets",
        "",
        "The claims above rest on one random exploration per dough (collect seed 0). `make spread` "
        f"collected both doughs again with seeds {', '.join(map(str, seeds))}, trained and ran "
        "fig2_planners, fig3a and fig3b with the same trial seeds, so only the data differ"
        + (f" (written by commit {manifest['git_commit'][:10]})" if manifest.get("git_commit") else "")
        + ". The bootstrap interval above knows only about the trials; this range also knows about the data.",
        "",
        *md_header("claim", "dough", "seed 0", *(f"seed {s}" for s in seeds), "range", "as the paper on"),
    ]
    for text, dough, value, unit in current:
        cells = [value] + [claim_value(table, s, text, dough, unit) for s in seeds]
        known = [c for c in cells if c == c]
        if unit == PERCENT:
            sign = paper.get(text)
            holds = sum((c > 0) == (sign > 0) for c in known) if sign is not None else 0
            span = f"{min(known):+.1f} to {max(known):+.1f} %"
        else:
            goals = float(unit.split()[1])
            holds = sum(c == goals for c in known)
            span = f"{min(known):g} to {max(known):g} {unit}"
        values = (format_value(c, unit) for c in cells)
        # Neither condition uses a model: every data set gives the same trials, one measurement.
        count = "one measurement (no model)" if text in model_free else f"{holds} of {len(known)}"
        lines.append(md_row(text, dough, *values, span, count))
    lines.append("")
    return lines
