"""`dough train`: fit the paper's dynamics model on collected sessions and say how good it is.

Two errors are reported, because they answer different questions:
- k-fold one-step error, the folds grouped by initialisation (scikit-learn's `GroupKFold`, the
  initialisations shuffled by the seed): how well the model predicts one roll of a ball it never saw.
  Within one ball each roll starts where the last ended, so folds of shuffled rows would score the
  model on the neighbours of rows it was fitted on;
- multi-step error on held-out trajectories (leave one initialisation out): how far the model drifts
  when a planner chains its predictions over a horizon, which is how MPC uses it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .errors import DataError
from .models import OUTPUT_NAMES, PolynomialDynamics, make_model
from .planning.rollout import project_states
from .recording import load_sessions
from .runs import check_output_path, write_json_atomic
from .units import counted

HORIZONS = (1, 5, 10)


@dataclass(frozen=True, eq=False)
class TrainingSet:
    """Transitions as arrays (metres): states (N, 3) = (l, w, h), actions (N, 2) = (ell, delta),
    next_states (N, 3); groups (N,) labels one trajectory, i.e. one initialisation of the dough
    ("<session folder under the data root>/episode"); steps (N,) its step."""

    states: np.ndarray
    actions: np.ndarray
    next_states: np.ndarray
    groups: np.ndarray
    steps: np.ndarray

    def __len__(self) -> int:
        return int(self.states.shape[0])

    def take(self, mask: np.ndarray) -> TrainingSet:
        return TrainingSet(*(getattr(self, f.name)[mask] for f in fields(self)))

    def concat(self, other: TrainingSet) -> TrainingSet:
        pairs = ((getattr(self, f.name), getattr(other, f.name)) for f in fields(self))
        return TrainingSet(*(np.concatenate(pair) for pair in pairs))


def load_training_set(data_root: Path | str, dough: str) -> TrainingSet:
    """Every collected transition of `dough` under `data_root` (any backend)."""
    df = load_sessions(data_root, dough, folders=True)
    if df.empty:
        raise DataError("training data: no transitions; collect some first (dough collect)")
    return TrainingSet(
        states=df[["l", "w", "h"]].to_numpy(float),
        actions=df[["ell", "delta"]].to_numpy(float),
        next_states=df[["l_next", "w_next", "h_next"]].to_numpy(float),
        groups=(df["folder"] + "/" + df["episode"].astype(str)).to_numpy(),
        steps=df["step"].to_numpy(int),
    )


def fit_model(
    data: TrainingSet,
    degree: int = 2,
    sample_weight: np.ndarray | None = None,
    *,
    model: str | None = None,
    seed: int = 0,
):
    """A PolynomialDynamics of `degree` (the paper's, and what MPC refits), or with `model` the zoo
    model of that name (dough_cli.models: poly2, poly3, gp, mlp, ensemble), fitted on `data`."""
    fresh = PolynomialDynamics(degree) if model is None else make_model(model, seed)
    return fresh.fit(data.states, data.actions, data.next_states, sample_weight)


def first_rows(data: TrainingSet, n: int) -> TrainingSet:
    """The first `n` transitions in recorded order (sessions by name, then initialisation and step):
    the data a collect stopped after n rolls would have given. DataError past the data's length."""
    if n > len(data):
        were = "was" if len(data) == 1 else "were"
        raise DataError(
            f"training data: --max-rows {n}, but only {counted(len(data), 'transition')} {were} collected"
        )
    return data.take(np.arange(len(data)) < n)


@dataclass(frozen=True)
class Timing:
    """fit_s: the final fit's wall time; batch_ms: predict on 1,000 rows in one call (CEM's way);
    single_ms: 1,000 calls of predict on one row each (Powell's way, for a model without a kernel
    form)."""

    fit_s: float
    batch_ms: float
    single_ms: float


def time_model(model, data: TrainingSet, fit_s: float) -> Timing:
    """Prediction time per 1,000 queries, the best of 3, on rows drawn from `data`."""
    idx = np.arange(1000) % len(data)
    s, a = data.states[idx], data.actions[idx]
    best_batch = best_single = float("inf")
    rows = [(s[i : i + 1], a[i : i + 1]) for i in range(1000)]
    for _ in range(3):
        t0 = time.perf_counter()
        model.predict(s, a)
        best_batch = min(best_batch, time.perf_counter() - t0)
        t0 = time.perf_counter()
        for st, ac in rows:
            model.predict(st, ac)
        best_single = min(best_single, time.perf_counter() - t0)
    return Timing(fit_s=fit_s, batch_ms=best_batch * 1e3, single_ms=best_single * 1e3)


@dataclass(frozen=True)
class TrainReport:
    """Errors in metres, per output (l, w, h). `kfold`: the folds of the one-step error, grouped by
    initialisation (fewer than asked for when there are fewer initialisations)."""

    dough: str
    n_samples: int
    n_trajectories: int
    kfold: int
    one_step_rmse: dict[str, float]
    one_step_r2: dict[str, float | None]  # None: the output never changed, R^2 is undefined
    multi_step_mae: dict[int, dict[str, float | None]] = field(default_factory=dict)  # None: diverged
    model_path: str = ""
    model: str | None = None  # the zoo name; None: the paper's poly2 file, reported without zoo fields
    rows: int | None = None  # --max-rows
    timing: Timing | None = None

    def to_dict(self) -> dict:
        extra = {}
        if self.model is not None:
            extra = {"model": self.model, "rows": self.rows}
            if self.timing is not None:
                extra["fit_time_s"] = self.timing.fit_s
                extra["predict_ms_per_1000_batch"] = self.timing.batch_ms
                extra["predict_ms_per_1000_single"] = self.timing.single_ms
        return {
            **extra,
            "dough": self.dough,
            "n_samples": self.n_samples,
            "n_trajectories": self.n_trajectories,
            "kfold": self.kfold,
            "kfold_groups": "initialisation",
            "one_step_rmse_m": self.one_step_rmse,
            "one_step_r2": self.one_step_r2,
            "multi_step_mae_m": {str(k): v for k, v in self.multi_step_mae.items()},
            "model_path": self.model_path,
        }


def kfold_one_step(
    data: TrainingSet, k: int, degree: int, seed: int, model: str | None = None
) -> tuple[int, dict, dict]:
    """The folds used, and RMSE (m) and R^2 of the predicted change of (l, w, h) out of fold: k folds
    of whole initialisations (`GroupKFold`, shuffled by `seed`), or one per initialisation when
    there are fewer than k."""
    from sklearn.metrics import r2_score
    from sklearn.model_selection import GroupKFold

    n_groups = len(set(data.groups.tolist()))
    if n_groups < 2:
        raise DataError(
            f"training data: {n_groups} initialisation; the k-fold error holds whole initialisations out, "
            "so it needs at least 2: collect more (dough collect)"
        )
    folds = min(k, n_groups)
    truth = data.next_states - data.states
    pred = np.empty_like(truth)
    splitter = GroupKFold(n_splits=folds, shuffle=True, random_state=seed)
    for train, test in splitter.split(data.states, groups=data.groups):
        fitted = fit_model(data.take(train), degree, model=model, seed=seed)
        pred[test] = fitted.predict_delta(data.states[test], data.actions[test])
    rmse = np.sqrt(np.mean((pred - truth) ** 2, axis=0))
    # An output that never changed has no R^2: NaN or -inf (reported as None), not scikit-learn's 1 or 0.
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = r2_score(truth, pred, multioutput="raw_values", force_finite=False)
    rmse_by_name = {name: float(v) for name, v in zip(OUTPUT_NAMES, rmse, strict=True)}
    return folds, rmse_by_name, _by_output(r2)


def _by_output(values: np.ndarray) -> dict[str, float | None]:
    """`values` by output name (l, w, h), None where NaN or infinite: the report is JSON, which has
    neither."""
    return {name: float(v) if np.isfinite(v) else None for name, v in zip(OUTPUT_NAMES, values, strict=True)}


def held_out_multi_step(
    data: TrainingSet, degree: int, model: str | None = None, seed: int = 0
) -> dict[int, dict[str, float | None]]:
    """Mean absolute error (m) after h chained predictions (h in HORIZONS) along recorded actions,
    leaving each trajectory out of the fit in turn. Windows start at every step of the held-out
    trajectory. None where the chained predictions ran away past overflow."""
    groups = list(dict.fromkeys(data.groups.tolist()))
    if len(groups) < 2:
        return {}
    errors: dict[int, list[np.ndarray]] = {h: [] for h in HORIZONS}
    for g in groups:
        held = data.groups == g
        fitted = fit_model(data.take(~held), degree, model=model, seed=seed)
        traj = data.take(held)
        order = np.argsort(traj.steps, kind="stable")
        states, actions, nxt = traj.states[order], traj.actions[order], traj.next_states[order]
        n = len(states)
        for h in HORIZONS:
            if n < h:
                continue
            starts = np.arange(n - h + 1)
            pred = states[starts].copy()
            # A model fitted on little data can run away when chained, up to overflow: that is a
            # result (it diverged), reported as such, not a numerical accident to warn about.
            with np.errstate(over="ignore", invalid="ignore"):
                for j in range(h):
                    # Chain exactly as the planners do, projecting onto physical sizes each step.
                    pred = project_states(fitted.predict(pred, actions[starts + j]))
                errors[h].append(np.abs(pred - nxt[starts + h - 1]))
    with np.errstate(over="ignore", invalid="ignore"):
        maes = {h: np.concatenate(errs).mean(axis=0) for h, errs in errors.items() if errs}
    return {h: _by_output(mae) for h, mae in maes.items()}


def default_model_path(data_root: Path | str, dough: str, model: str | None, rows: int | None) -> Path:
    """DATA/models/<dough>.json for the paper's model on all the data; else <dough>-<model>[-n<rows>].json
    (poly2 keeps the bare name: A-n50.json)."""
    kind = "" if model in (None, "poly2") else f"-{model}"
    first = "" if rows is None else f"-n{rows}"
    return Path(data_root) / "models" / f"{dough}{kind}{first}.json"


def train(
    dough: str,
    data_root: Path | str = "data",
    model_path: Path | str | None = None,
    *,
    degree: int = 2,
    kfold: int = 5,
    seed: int = 0,
    manifest: dict | None = None,
    model: str | None = None,
    max_rows: int | None = None,
    force: bool = False,
) -> TrainReport:
    """Fit on every session of `dough` (the first `max_rows` transitions with it), validate, save
    the model JSON and a report beside it. `model`: a zoo name (dough_cli.models); None is the
    paper's polynomial of `degree`, saved and reported without the zoo's fields on all the rows, and
    with them, as poly<degree>, on the first `max_rows` (any degree, not only the zoo's). DataError
    before any fitting when the model or its report would have to replace a folder (ConfigError
    when the model's path does not end in .json or sits under a file), and before writing anything
    when the fitted model falls outside the physical range a model file must keep
    (`PolynomialDynamics.save`). An existing model file is replaced only with `force`."""
    name = model if model is not None or max_rows is None else f"poly{degree}"
    path = default_model_path(data_root, dough, name, max_rows) if model_path is None else Path(model_path)
    # A folder (".", "/", "" as given) has no name for with_suffix to build the report's from.
    for target in [path] if path.is_dir() else [path, path.with_suffix(".report.json")]:
        if target.is_dir():
            raise DataError(f"{target}: is a folder; give --output the path of a .json file to write")
    check_output_path(path, "--output", "a .json model file", ".json")  # a .txt would hold JSON
    if path.exists() and not force:
        raise DataError(
            f"{path}: a model is already there (with {path.with_suffix('.report.json').name}); pass --force "
            "to replace both, or --output another file"
        )
    data = load_training_set(data_root, dough)
    if max_rows is not None:
        data = first_rows(data, max_rows)
    n_groups = len(set(data.groups.tolist()))
    if max_rows is not None and n_groups < 2:
        # The first rolls of one ball: no initialisation to hold out, so no validation, only the fit.
        folds, rmse, r2, multi = 0, {}, {}, {}
    else:
        folds, rmse, r2 = kfold_one_step(data, kfold, degree, seed, model=model)
        multi = held_out_multi_step(data, degree, model=model, seed=seed)
    t0 = time.perf_counter()
    fitted = fit_model(data, degree, model=model, seed=seed)
    fit_s = time.perf_counter() - t0
    if name is not None and fit_s < 2.0:  # a fast fit's first time is mostly importing scikit-learn
        t0 = time.perf_counter()
        fit_model(data, degree, model=model, seed=seed)
        fit_s = min(fit_s, time.perf_counter() - t0)
    timing = time_model(fitted, data, fit_s) if name is not None else None
    record = None
    if name not in (None, "poly2") or max_rows is not None:  # poly2 on all rows: the paper's file, unmarked
        record = {"training": {"dough": dough, "model": name, "rows": max_rows}}
    fitted.save(path, extra=record)
    report = TrainReport(
        dough=dough, n_samples=len(data), n_trajectories=n_groups, kfold=folds, one_step_rmse=rmse,
        one_step_r2=r2, multi_step_mae=multi, model_path=str(path), model=name, rows=max_rows,
        timing=timing,
    )  # fmt: skip
    write_json_atomic(path.with_suffix(".report.json"), {**report.to_dict(), "manifest": manifest or {}})
    return report
