"""results/REPORT.md and the calibration figures (paper Fig. 5, Table I), from what is on disk
(`dough report`, `write_report`).

Where every number of the report comes from:

- the paper's own numbers: CONFIGS/paper.yaml (each claim's percentage as the paper prints it, Table
  I's water and proxy stiffness), labelled "paper" in the report;
- the simulator's: RESULTS/<experiment>/trials.csv and steps.csv, DATA/calibration/ (force data and
  model, stiffness.json), and the settings each experiment ran with, RESULTS/<experiment>/
  experiment.json (goal tolerance epsilon, step caps, the doughs' volumes, the sub-step, the
  fingertip clearance, the camera pose), with the collect seeds from DATA/sim/<dough>/<session>/
  meta.json. Where no experiment has been run, the configured values stand in: epsilon from
  CONFIGS/roll/default.yaml, the bounds from CONFIGS/actions.yaml, the simulator's settings that
  every command runs with (written out in configs/sim.yaml).

Two simulator measurements stay text, in the list of departures, quoted from docs/simulator.md where
they are measured: how much less the default sub-step lengthens the log than a finer one, and how
short perception reads l.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pandas as pd
from pydantic import BaseModel, ValidationError

from ..config import DoughConfig
from ..config.backend import SimBackendConfig
from ..config.base import format_validation_error
from ..config.identify import load_identify_config
from ..config.paper import Paper, load_paper
from ..config.planning import RollConfig
from ..config.project import load_named
from ..config.rig import ActionBounds
from ..errors import DataError
from ..geometry import goal_state
from ..recording import load_sessions, read_meta
from ..units import METRES_PER
from . import FAILED_TRIALS_RULE
from .provenance import missing_trials
from .report_calibration import plot_force, table1
from .report_identify import identification_section
from .report_models import models_section
from .spread import POWELL_VS_CEM, powell_wins, spread_section
from .store import META_FILE, TRIALS_FILE
from .tables import CI, TRIAL_ID, Claim, md_header, md_row, read_fingerprint, read_steps, read_trials
from .trends import fig4_section
from .verdicts import NO_INTERVAL, pct, survival_section

M = TypeVar("M", bound=BaseModel)

INCH = METRES_PER["in"]
REPORT_FILE = "REPORT.md"
EPSILON_FACTORS = (1.0, 1.5, 2.0)  # the looser tolerances the claims are recounted under


# The paper's claims (Sec. VI): (key in configs/paper.yaml's claims, text, experiment, better, baseline).
# The paper's numbers come from that file (`paper_claims`).
CLAIM_SPECS = (
    ("heuristic_vs_random", "heuristic vs random (fewer steps)", "fig2_planners", "heuristic", "random"),
    ("cem_vs_heuristic", "CEM vs heuristic", "fig2_planners", "CEM", "heuristic"),
    ("powell_vs_heuristic", "Powell vs heuristic", "fig2_planners", "Powell", "heuristic"),
    ("iterative_vs_fixed", "iterative vs fixed model", "fig3a_fixed_vs_iterative", "iterative", "fixed"),
    ("stiffness_init", "stiffness init vs incorrect init", "fig3b_stiffness_init", "stiffness", "incorrect"),
)


def paper_claims(paper: Paper) -> tuple[Claim, ...]:
    """The report's claims, each with the paper's percentage (and +/-) as configs/paper.yaml has it."""
    claims = []
    for key, text, experiment, better, baseline in CLAIM_SPECS:
        stated = paper.claims[key]
        spread = "" if stated.plus_minus is None else f" +/- {stated.plus_minus:g}"
        paper_text = f"{stated.percent:g}{spread} %"
        claims.append(Claim(text, paper_text, experiment, better, baseline, stated.percent))
    return tuple(claims)


# ------------------------------------------------------------------------------------ what was run
@dataclass(frozen=True)
class RunSettings:
    """What one experiment's trials ran with, read back from its experiment.json."""

    epsilon: dict[tuple[str, str], float]  # (condition, dough) -> goal tolerance (m)
    volume_m3: dict[str, float]  # dough -> volume, which sets the goal's shape
    backend: SimBackendConfig | None  # None: not the simulator
    bounds: ActionBounds


def _from_file(model: type[M], data: Any, source: str) -> M:
    """`data` of a results file as `model`; a mismatch is a DataError naming the file and field."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise DataError(format_validation_error(source, exc, model)) from None


def read_run_settings(directory: Path | str) -> RunSettings:
    """The epsilon, doughs, simulator and bounds an experiment ran with (its experiment.json)."""
    path = Path(directory) / META_FILE
    fingerprint = read_fingerprint(directory)
    try:
        conditions = list(fingerprint["conditions"])
        backend, bounds = fingerprint["backend"], fingerprint["bounds"]
    except (KeyError, TypeError):
        raise DataError(f"{path}: has no fingerprint; is this a dough compare results folder?") from None
    epsilon, volume = {}, {}
    for i, c in enumerate(conditions):
        where = f"{path}: fingerprint.conditions[{i}]"
        if not isinstance(c, dict) or "label" not in c:
            raise DataError(f"{where}: not a condition (no label)")
        dough = _from_file(DoughConfig, c.get("dough"), f"{where}.dough")
        roll = _from_file(RollConfig, c.get("roll"), f"{where}.roll")
        epsilon[(str(c["label"]), dough.name)] = roll.epsilon
        volume[dough.name] = dough.volume_m3
    sim = (
        _from_file(SimBackendConfig, backend, f"{path}: fingerprint.backend")
        if isinstance(backend, dict) and backend.get("kind") == "sim"
        else None
    )
    return RunSettings(epsilon, volume, sim, _from_file(ActionBounds, bounds, f"{path}: fingerprint.bounds"))


def camera_tilt_deg(sim: SimBackendConfig) -> float:
    """Angle between the camera's line of sight and straight down."""
    sight = np.subtract(sim.camera.look_at, sim.camera.position)
    return math.degrees(math.atan2(math.hypot(sight[0], sight[1]), -sight[2]))


def collect_seeds(data_root: Path) -> list[int]:
    """The seeds of the simulator sessions under DATA/sim/ (what the models were trained on)."""
    return sorted({int(read_meta(p.parent)["seed"]) for p in Path(data_root).glob("sim/*/*/meta.json")})


def recount(
    trials: pd.DataFrame,
    steps: pd.DataFrame,
    goals: dict[tuple[str, float], np.ndarray],
    eps: float | Mapping[tuple[str, str], float],
):
    """Counted steps had the goal tolerance been `eps` (>= the one run; one value, or one per
    (condition, dough)): a trial counts as reached at the first recorded step whose state is within
    eps of its goal; otherwise it keeps the cap. Only valid for eps at least the experiment's: a
    tighter one would have let trials run on."""
    out = trials.copy()
    first = {}  # trial -> the step count at its first hit; a trial with none keeps its cap
    for k, g in steps.groupby(TRIAL_ID):
        goal = goals[(k[1], float(k[2]))]
        tolerance = eps[(k[0], k[1])] if isinstance(eps, Mapping) else eps
        d = np.linalg.norm(g[["l_next", "w_next", "h_next"]].to_numpy(float) - goal, axis=1)
        hit = np.flatnonzero(d < tolerance)
        if hit.size:
            first[k] = int(g["step"].to_numpy()[hit[0]]) + 1
    rows = zip(*(out[c] for c in TRIAL_ID), out["max_steps"], strict=True)
    out["steps_counted"] = [first.get(tuple(k), cap) for *k, cap in rows]
    return out


def _goals(trials: pd.DataFrame, volume_m3: Mapping[str, float]) -> dict[tuple[str, float], np.ndarray]:
    """The goal (l, w, h) of every (dough, goal) of the trials, for the doughs the experiment ran."""
    goals = {}
    for dough, goal_in in trials[["dough", "goal_in"]].drop_duplicates().itertuples(index=False):
        if dough not in volume_m3:
            raise DataError(f"trials of dough {dough}, which the experiment's experiment.json does not hold")
        goals[(dough, float(goal_in))] = goal_state(goal_in * INCH, volume_m3[dough]).lwh
    return goals


# ------------------------------------------------------------------------------------ the report
def _mm(value: float) -> str:
    return f"{value * 1e3:.1f} mm"


def _either(values: Iterable[float], fmt) -> str:
    """One setting as text; where experiments differ, each of their values."""
    return " or ".join(fmt(v) for v in sorted(set(values)))


def _epsilon_text(settings: Mapping[str, RunSettings], configs: Path) -> tuple[str, float | None]:
    """The header's sentence on epsilon, and the one epsilon every experiment used (None if not)."""
    used = {e for s in settings.values() for e in s.epsilon.values()}
    if not used:  # no experiment run: the goal tolerance of CONFIGS/roll/default.yaml
        used = {load_named(RollConfig, "roll", "default", configs).epsilon}
    if len(used) == 1:
        eps = next(iter(used))
        return f"Goal tolerance epsilon = {eps * 1e3:.1f} mm ({eps / INCH:.2f} in) over (l, w, h).", eps
    each = ", ".join(f"{_either(s.epsilon.values(), _mm)} ({name})" for name, s in settings.items())
    return f"Goal tolerance epsilon over (l, w, h), as each experiment ran: {each}.", None


def _epsilon_column(factor: float, eps: float | None) -> str:
    return f"epsilon x {factor:g}" + ("" if eps is None else f" ({factor * eps * 1e3:.1f} mm)")


def _exploration_reach(data_root: Path, configs: Path) -> list[str]:
    """How far each dough's random exploration got, against the longest goal an experiment of the
    paper sets that dough (configs/paper.yaml); [] without sessions."""
    goals: dict[str, float] = {}
    for experiment in load_paper(configs).experiments.values():
        named = experiment.goals_in if isinstance(experiment.goals_in, dict) else {experiment.dough: max(
            experiment.goals_in)}  # fmt: skip
        for dough, goal in named.items():
            goals[dough] = max(goals.get(dough, 0.0), goal)
    lines = []
    for dough, goal in sorted(goals.items()):
        try:
            rows = load_sessions(data_root, dough)
        except DataError:
            continue
        longest = float(rows["l_next"].max())
        if longest < goal * INCH:
            lines.append(
                f"- Random exploration of dough {dough} ({len(rows)} rolls) reaches {longest * 1e3:.0f} mm "
                f"({longest / INCH:.1f} in), short of its longest goal, {goal:g} in: past that the model of "
                f"{dough} extrapolates, and those rows are the least certain."
            )
    return lines


def _departures(settings: Mapping[str, RunSettings], data_root: Path, configs: Path) -> list[str]:
    setups = [(s.backend, s.bounds) for s in settings.values() if s.backend is not None]
    if not setups:
        # No experiment run: the simulator's settings every command uses (configs/sim.yaml writes them
        # out) and CONFIGS/actions.yaml.
        setups = [(SimBackendConfig(), load_named(ActionBounds, "top", "actions", configs))]
    substep = _either((sim.numerics.max_rotation_per_substep_deg for sim, _ in setups), lambda v: f"{v:g}")
    angles = _either((sim.numerics.n_angles for sim, _ in setups), lambda v: f"{v:d}")
    tilt = _either((camera_tilt_deg(sim) for sim, _ in setups), lambda v: f"{v:.0f}")
    clearance = _either((b.tip_clearance for _, b in setups), lambda v: f"{v * 1e3:g} mm")
    seeds = collect_seeds(data_root)
    seed = f" seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}" if seeds else ""
    return [
        "- The dough is a reduced-order slice model, not a continuum.",
        f"- A roll is integrated in sub-steps of at most {substep} degrees of log rotation, on {angles} "
        "polar angles, converged but not exactly: finer integration rolls both doughs somewhat further "
        '(docs/simulator.md, "Discretisation", measures by how much).',
        "- Its least-known parameters were identified against the paper's planner-free observations "
        "only (`dough identify`; its targets and residuals are listed above): every claim is held out.",
        f"- The camera's {tilt} degree tilt hides the far end of a log, so perception reads l short "
        '(docs/simulator.md, "With the camera and perception in the loop").',
        "- The action space departs from the paper's in one bound: the fingertips stay "
        f"{clearance} above the table (delta <= h - {clearance}, not delta <= h), so that a roll never "
        "drags them along it (docs/method.md).",
        *_exploration_reach(data_root, configs),
        f"- Every model-based row rests on one random exploration per dough (`dough collect`{seed}). "
        "`scripts/realisations.py` runs the claims again on other collect seeds; docs/simulator.md "
        '("Other data sets") gives how far each claim moves.',
    ]


def _check_conditions(results: Path, claims: Iterable[Claim], trials_of: Mapping, settings: Mapping) -> dict:
    """claim -> a condition of it that its experiment plans but has no trial of yet (a killed run); a
    DataError naming the trials file where it plans none (one's own experiment of the paper's name)."""
    waiting = {}
    for c in (c for c in claims if c.experiment in trials_of):
        have = trials_of[c.experiment].condition
        missing = [x for x in (c.better, c.baseline) if x not in set(have)]
        if not missing:
            continue
        if not set(missing) <= {label for label, _ in settings[c.experiment].epsilon}:
            raise DataError(
                f"{results / c.experiment / TRIALS_FILE}: no condition {missing[0]!r} (it has "
                f"{', '.join(dict.fromkeys(have))}), which the report's claim {c.text!r} reads; give an "
                f"experiment of conditions of your own a name other than {c.experiment} (--set name=...)"
            )
        waiting[c] = missing[0]
    return waiting


def write_report(results: Path | str, data_root: Path | str, configs: Path | str) -> Path:
    """Draw Fig. 5 and Table I and write RESULTS/REPORT.md: each claim of the paper against the
    simulator's number, per dough, and recounted under looser goal tolerances. An experiment not yet
    run is listed as such; missing force data is a DataError."""
    results, data_root, configs = Path(results), Path(data_root), Path(configs)
    paper = load_paper(configs)
    claims = paper_claims(paper)
    experiments = [
        name
        for name in dict.fromkeys(c.experiment for c in claims)
        if (results / name / TRIALS_FILE).is_file()
    ]
    settings = {name: read_run_settings(results / name) for name in experiments}
    trials_of = {name: read_trials(results / name) for name in experiments}
    waiting = _check_conditions(results, claims, trials_of, settings)
    ready = [c for c in claims if c not in waiting]  # those a killed run has trials of both sides of
    plot_force(data_root, results / "fig5_force", configs)
    rows, per_dough, sens = [], [], []
    for claim in claims:
        directory = results / claim.experiment
        if claim.experiment not in trials_of or claim in waiting:
            why = f"no {waiting[claim]} trials in {directory / TRIALS_FILE}" if claim in waiting else None
            rows.append(f"| {claim.text} | {claim.paper} | not run ({why or f'{directory} missing'}) | | |")
            continue
        trials, run = trials_of[claim.experiment], settings[claim.experiment]
        cmp = claim.compare(trials)
        # read_trials parses `reached` as bool (a value of any other spelling is a DataError)
        rate = {c: trials[trials.condition == c]["reached"].mean() for c in (claim.better, claim.baseline)}
        same_sign = (cmp.percent > 0) == (claim.paper_percent > 0)
        clear = cmp.ci_low > 0 if claim.paper_percent > 0 else cmp.ci_high < 0
        doubt = "the CI includes zero" if cmp.has_interval else NO_INTERVAL
        match = ("yes" if clear else f"yes, but {doubt}") if same_sign else "no"
        rates = f"{rate[claim.better]:.0%} / {rate[claim.baseline]:.0%}"
        rows.append(md_row(claim.text, claim.paper, pct(cmp), rates, match))
        per_dough += [md_row(claim.text, dough, pct(c)) for dough, c in claim.per_dough(trials).items()]
        steps = read_steps(directory)
        goals = _goals(trials, run.volume_m3)
        looser = [{k: f * e for k, e in run.epsilon.items()} for f in EPSILON_FACTORS]
        percents = [claim.compare(recount(trials, steps, goals, eps)).percent for eps in looser]
        sens.append(md_row(claim.text, *(f"{p:+.1f} %" for p in percents)))
    won = powell_wins(trials_of["fig2_planners"]) if "fig2_planners" in trials_of else None
    if won is not None:
        wins, goals = won
        rows.append(
            f"| {POWELL_VS_CEM} | every goal | on {wins} of {goals} goals | | "
            f"{'yes' if wins == goals else 'no'} |"
        )
    try:
        tab = table1(data_root, results / "table1_stiffness", paper)
        tolerance = 100 * load_identify_config(configs).palpation.tolerance  # identification's own
        for r in tab.itertuples():
            ok = abs(r.error_percent) <= tolerance
            within = f"{tolerance:g} %"
            rows.append(
                f"| Table I stiffness, {r.water_g:g} g water ({r.dough}) | {r.paper_n_per_mm:.2f} N/mm | "
                f"{r.estimate_n_per_mm:.2f} +/- {r.std_n_per_mm:.2f} N/mm ({r.error_percent:+.0f} %) | | "
                f"{f'within {within}' if ok else f'off by more than {within}'} |"
            )
    except DataError as exc:
        rows.append(f"| Table I | | not available: {exc} | | |")
    epsilon_sentence, eps = _epsilon_text(settings, configs)
    short = missing_trials(results, data_root, configs)  # experiments holding fewer trials than asked for
    lines = [
        "# Reproducing Matl & Bajcsy on the simulator",
        "",
        "Generated by `make figures` (`dough report`) from the files under "
        "`results/` and `data/`. Positive percentages mean the first method needed fewer steps. "
        f"{FAILED_TRIALS_RULE} Brackets: {CI} bootstrap interval over trials. {epsilon_sentence}",
        "",
        *(f"- {line}" for line in short),
        *([""] if short else []),
        "## The paper's claims",
        "",
        *md_header(
            "claim", "paper", f"simulator ({CI} CI)", "success rate (better / baseline)", "direction matches"
        ),
        *rows,
        "",
        "## Per dough",
        "",
        *md_header("claim", "dough", f"simulator ({CI} CI)"),
        *per_dough,
        "",
        *identification_section(data_root),
        *spread_section(results, ready),
        *survival_section(results, ready, trials_of, paper.report.as_the_paper_share),
        *fig4_section(results, configs),
        "## Sensitivity to epsilon",
        "",
        "Recounted from the recorded steps: a trial counts as reached at the first step within the "
        "looser tolerance (a tighter one cannot be recounted: those trials would have rolled on).",
        "",
        *md_header("claim", *(_epsilon_column(f, eps) for f in EPSILON_FACTORS)),
        *sens,
        "",
        "## Where the simulator departs from the real rig",
        "",
        'See docs/simulator.md ("Known departures from real dough") and docs/method.md. In short:',
        "",
        *_departures(settings, data_root, configs),
        "",
        *models_section(results, data_root),
        "Figures: " + ", ".join(f"`{p.relative_to(results)}`" for p in _figures(results)),
        "",
    ]
    path = results / REPORT_FILE
    path.write_text("\n".join(lines))
    return path


# What else may sit under RESULTS, and is not the paper's: `dough roll` sessions, `dough replay` checks.
NOT_REPORTED = frozenset({"rolls", "replay"})


def _figures(results: Path) -> list[Path]:
    """The report's figures: every experiment's and Table I's and Fig. 5's, in name order."""
    return sorted(p for p in results.glob("*/*.png") if p.parent.name not in NOT_REPORTED)
