"""Experiments: the paper's comparisons (conditions x goals x trials of MPC episodes) run on any
executor and resumed after a crash, their tables, figures drawn like the paper's, and the report
(results/REPORT.md) of every claim.

Layer 6: uses the workflows (loop, collect, rolling, stiffness) and everything below; only the CLI uses it.
"""

import importlib
from typing import TYPE_CHECKING, Any

# Imported on first use (PEP 562): a `dough compare` worker process needs only the runner, not the
# tables' scipy.stats and pandas or the figures' matplotlib, and it starts once per core.
_EXPORTS = {
    "actions": ("ActionsResult", "action_trends", "run_actions"),
    "executors": ("EXECUTORS", "execute"),
    "plan": ("TrialSpec", "plan_trials", "resolve_conditions", "trial_seed"),
    "runner": (
        "ExperimentRun", "TrialResult", "run_experiments", "run_trial", "write_outputs",
    ),
    "store": ("STEP_COLUMNS", "TIMING_COLUMNS", "TRIAL_COLUMNS"),
    "tables": (
        "PercentComparison", "add_counted_steps", "percent_fewer_steps", "read_steps",
        "read_trials", "summarise", "t_half_width",
    ),
    "report": ("write_report",),
}  # fmt: skip
# How the tables count a trial that failed; here, not in tables.py, so `dough compare --help` can
# say it without loading pandas.
FAILED_TRIALS_RULE = (
    "A trial that did not reach the goal (step cap, overshoot, no feasible action, out of the "
    "workspace, dough lost from view) enters mean_steps, ci95_steps and every percentage with its "
    "condition's step cap (max_steps), not with the step it stopped at; success_rate counts such "
    "trials and mean_steps_reached averages the reached trials alone."
)
_SOURCES = {name: module for module, names in _EXPORTS.items() for name in names}

if TYPE_CHECKING:
    from .actions import ActionsResult, action_trends, run_actions
    from .executors import EXECUTORS, execute
    from .plan import TrialSpec, plan_trials, resolve_conditions, trial_seed
    from .report import write_report
    from .runner import ExperimentRun, TrialResult, run_experiments, run_trial, write_outputs
    from .store import STEP_COLUMNS, TIMING_COLUMNS, TRIAL_COLUMNS
    from .tables import (
        PercentComparison,
        add_counted_steps,
        percent_fewer_steps,
        read_steps,
        read_trials,
        summarise,
        t_half_width,
    )


def __getattr__(name: str) -> Any:
    if name not in _SOURCES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_SOURCES[name]}", __name__), name)
    globals()[name] = value
    return value


__all__ = [
    "EXECUTORS", "FAILED_TRIALS_RULE", "STEP_COLUMNS", "TIMING_COLUMNS", "TRIAL_COLUMNS", "ActionsResult",
    "ExperimentRun", "PercentComparison", "TrialResult", "TrialSpec", "action_trends", "add_counted_steps",
    "execute", "percent_fewer_steps", "plan_trials", "read_steps", "read_trials", "resolve_conditions",
    "run_actions", "run_experiments", "run_trial", "summarise", "t_half_width",
    "trial_seed", "write_outputs", "write_report",
]  # fmt: skip
