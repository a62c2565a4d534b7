"""Stiffness by palpation (paper Sec. IV-G, after Matl & Bajcsy's StRETcH work).

1. Force model. Press the hand's band onto a rigid 30 mm hemispherical indenter on a force sensor
   over a grid of band lengths ell and indentation depths delta; fit F = h(ell, delta).
2. Palpation. Press the band onto the dough from above at increasing depth until the camera sees the
   dough's top deflect by at least `threshold`. The band is then stretched by (delta - deflection)
   (the hand went down by delta, the dough gave way by the deflection), so the force it applies is
   h(ell, delta - deflection); the proxy stiffness is that force over the deflection, in N/mm.
3. Blending. beta = (sigma - sigma_hydrated) / (sigma_dry - sigma_hydrated), clipped, weights the
   dry and hydrated dough models (dynamics.BlendedDynamics).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .backends import Backend, Palpates, PressesIndenter, make_backend, require
from .config.calibration import CalibrationConfig
from .config.dough import DoughConfig
from .errors import DataError
from .perception.features import extract_state
from .runs import check_file_size, write_atomic, write_json_atomic
from .types import DepthFrame, DoughState
from .units import MAX_LENGTH_M, short_repr

MAX_JSON_BYTES = 10 << 20  # force_model.json and stiffness.json are a few KB
MAX_FORCE_CSV_BYTES = 64 << 20  # force_data.csv: 100 x 100 grid points x 100 repeats is ~40 MB


def _read_json(path: Path, what: str, fix: str) -> Any:
    """A JSON file's value; DataError naming `path` when it is too large, not UTF-8 or not JSON."""
    check_file_size(path, MAX_JSON_BYTES, what)
    try:
        return json.loads(path.read_bytes().decode("utf-8"))
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno}){fix}") from None
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not UTF-8 text (byte {exc.start}); the file is damaged{fix}") from None
    except (ValueError, RecursionError) as exc:  # a 5000-digit number, nesting past the stack
        raise DataError(f"{path}: not usable as {what} ({short_repr(str(exc))}){fix}") from None


FORCE_FORMAT = "dough-force-model"
FORCE_COLUMNS = ("ell", "delta", "force", "repeat")

# Monomials ell^i delta^j with j >= 1: each is increasing in ell and delta on the positive quadrant
# and vanishes at delta = 0, so non-negative coefficients make h monotone with h(ell, 0) = 0.
FORCE_TERMS = ((0, 1), (0, 2), (1, 1), (1, 2), (2, 1), (0, 3), (2, 2))


# ------------------------------------------------------------------------------------ force model
def _number(value: Any) -> float:
    """A JSON number as a float; booleans, strings and the like are a ValueError."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{short_repr(value)} is not a number")
    return float(value)


def force_grid(ells: list[float], deltas: list[float]) -> list[tuple[float, float]]:
    return [(e, d) for e in ells for d in deltas]


def measure_force_data(
    backend: PressesIndenter,
    ells: list[float],
    deltas: list[float],
    repeats: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> pd.DataFrame:
    """Force (N) at every (ell, delta) of the grid (m), `repeats` times: columns FORCE_COLUMNS.
    ConfigError before the first press if the backend has no indenter."""
    require(backend, PressesIndenter, "press the band onto the force sensor's indenter")
    rows = []
    grid = force_grid(ells, deltas)
    total = len(grid) * repeats
    for r in range(repeats):
        for ell, delta in grid:
            rows.append((ell, delta, float(backend.press_indenter(ell, delta)), r))
            if progress is not None:
                progress(len(rows), total)
    return pd.DataFrame(rows, columns=list(FORCE_COLUMNS))


def write_force_data(path: Path | str, df: pd.DataFrame) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [",".join(FORCE_COLUMNS)]
    lines += [f"{r.ell!r},{r.delta!r},{r.force!r},{int(r.repeat)}" for r in df.itertuples()]
    write_atomic(path, "\n".join(lines) + "\n")
    return path


def read_force_data(path: Path | str) -> pd.DataFrame:
    """Read a force CSV, naming the first bad row and column on error."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no force data; measure it first: dough calibrate-stiffness --force-model")
    check_file_size(path, MAX_FORCE_CSV_BYTES, "force data")
    try:
        text = path.read_bytes().decode("utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not UTF-8 text (byte {exc.start}); the file is damaged") from None
    if not text or text[0].strip() != ",".join(FORCE_COLUMNS):
        raise DataError(f"{path}: header must be {','.join(FORCE_COLUMNS)}")
    rows = []
    for n, line in enumerate(text[1:], start=1):
        parts = line.split(",")
        if len(parts) != len(FORCE_COLUMNS):
            raise DataError(f"{path}: row {n}: expected {len(FORCE_COLUMNS)} fields, got {len(parts)}")
        values = []
        for col, raw in zip(FORCE_COLUMNS, parts, strict=True):
            try:
                v = float(raw)
            except ValueError:
                raise DataError(f"{path}: row {n}, column {col}: {short_repr(raw)} is not a number") from None
            if not math.isfinite(v) or (col != "force" and v < 0):
                raise DataError(
                    f"{path}: row {n}, column {col}: {short_repr(raw)} must be finite and non-negative"
                )
            if col in ("ell", "delta") and v > MAX_LENGTH_M:
                raise DataError(
                    f"{path}: row {n}, column {col}: {short_repr(raw)} m is beyond the physical range "
                    f"(0 to {MAX_LENGTH_M:g} m)"
                )
            values.append(v)
        rows.append(values)
    if not rows:
        raise DataError(f"{path}: holds no measurements")
    return pd.DataFrame(rows, columns=list(FORCE_COLUMNS))


@dataclass
class ForceModel:
    """F = h(ell, delta) = sum_k c_k (ell/ell_ref)^i_k (delta/delta_ref)^j_k with every c_k >= 0 (N),
    fitted by non-negative least squares: monotone in ell and delta by construction.

    Learned: coef_ (N per term), rmse_ (N), max_abs_error_ (N), n_samples_.
    """

    ell_ref: float = 0.08
    delta_ref: float = 0.04

    def _basis(self, ell: np.ndarray, delta: np.ndarray) -> np.ndarray:
        e = np.asarray(ell, float) / self.ell_ref
        d = np.maximum(np.asarray(delta, float), 0.0) / self.delta_ref
        return np.stack([e**i * d**j for i, j in FORCE_TERMS], axis=-1)

    def fit(self, ell, delta, force) -> ForceModel:
        basis = self._basis(ell, delta)
        force = np.asarray(force, float)
        if basis.shape[0] < len(FORCE_TERMS):
            raise DataError(
                f"force data: {basis.shape[0]} points cannot fit {len(FORCE_TERMS)} terms; measure more"
            )
        from scipy.optimize import nnls  # slow to import; only fitting the force model needs it

        self.coef_, _ = nnls(basis, force)
        err = basis @ self.coef_ - force
        self.rmse_ = float(np.sqrt(np.mean(err**2)))
        self.max_abs_error_ = float(np.max(np.abs(err)))
        self.n_samples_ = int(force.size)
        return self

    def predict(self, ell, delta) -> np.ndarray:
        """Force (N) the band applies at band length ell and band deflection delta (m); any shapes."""
        if not hasattr(self, "coef_"):
            raise DataError("force model is not fitted; run dough calibrate-stiffness --force-model")
        return self._basis(ell, delta) @ self.coef_

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORCE_FORMAT,
            "terms": [list(t) for t in FORCE_TERMS],
            "ell_ref": self.ell_ref,
            "delta_ref": self.delta_ref,
            "coef": self.coef_.tolist(),
            "rmse_n": self.rmse_,
            "max_abs_error_n": self.max_abs_error_,
            "n_samples": self.n_samples_,
        }

    def save(self, path: Path | str, extra: dict[str, Any] | None = None) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(path, {**self.to_dict(), **(extra or {})})
        return path

    @classmethod
    def load(cls, path: Path | str) -> ForceModel:
        path = Path(path)
        if not path.is_file():
            raise DataError(f"{path}: no force model; fit it first: dough calibrate-stiffness --force-model")
        data = _read_json(path, "a force model", "; refit the force model")
        if not isinstance(data, dict) or data.get("format") != FORCE_FORMAT:
            raise DataError(f"{path}: not a force model (format must be {FORCE_FORMAT!r})")
        terms = data.get("terms", [])
        if not isinstance(terms, list) or [tuple(t) if isinstance(t, list) else t for t in terms] != list(
            FORCE_TERMS
        ):
            raise DataError(
                f"{path}: terms {short_repr(terms)} differ from this version's; refit the force model"
            )
        coef = data.get("coef")
        if not isinstance(coef, list) or len(coef) != len(FORCE_TERMS):
            raise DataError(f"{path}: coef must be a list of {len(FORCE_TERMS)} numbers")
        try:
            arr = np.array(coef, float)
            model = cls(ell_ref=_number(data["ell_ref"]), delta_ref=_number(data["delta_ref"]))
            rmse = _number(data.get("rmse_n", math.nan))
            max_abs = _number(data.get("max_abs_error_n", math.nan))
            n_samples = data.get("n_samples", 0)
            if isinstance(n_samples, bool) or not isinstance(n_samples, int) or not 0 <= n_samples <= 10**12:
                raise ValueError(f"n_samples {short_repr(n_samples)} is not a count")
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise DataError(
                f"{path}: malformed field ({short_repr(str(exc))}); refit the force model"
            ) from None
        if not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise DataError(f"{path}: coef must be finite and non-negative (a monotone model)")
        for name, ref in (("ell_ref", model.ell_ref), ("delta_ref", model.delta_ref)):
            if not (math.isfinite(ref) and 0 < ref <= MAX_LENGTH_M):
                raise DataError(
                    f"{path}: {name} must be a length in (0, {MAX_LENGTH_M:g}] m; refit the force model"
                )
        model.coef_ = arr
        model.rmse_ = rmse
        model.max_abs_error_ = max_abs
        model.n_samples_ = n_samples
        return model


# ------------------------------------------------------------------------------------ palpation
@dataclass(frozen=True)
class PalpationReading:
    """One palpation: the press depth at which the deflection was seen (m), the deflection (m), the
    predicted force (N) and their ratio (N/mm)."""

    delta: float
    deflection: float
    force: float
    stiffness_n_per_mm: float


@dataclass(frozen=True)
class StiffnessEstimate:
    readings: tuple[PalpationReading, ...]

    @property
    def values(self) -> np.ndarray:
        return np.array([r.stiffness_n_per_mm for r in self.readings])

    @property
    def mean(self) -> float:
        return float(np.mean(self.values))

    @property
    def std(self) -> float:
        return float(np.std(self.values, ddof=1)) if len(self.readings) > 1 else 0.0


def palpate_once(
    backend: Backend,
    force_model: ForceModel,
    perceive: Callable[[DepthFrame], DoughState],
    seed: int,
    *,
    ell: float,
    step: float,
    max_depth: float,
    threshold: float,
    table_z: float = 0.0,
) -> PalpationReading:
    """Palpate a fresh ball at its perceived highest point: press deeper by `step` until the
    perceived top is `threshold` lower than before the first press (all m; `table_z` places the
    fingertips in the world)."""
    first = perceive(backend.reset(seed))
    top = first.h
    delta = 0.0
    while delta + step <= max_depth + 1e-12:
        delta += step
        frame = backend.palpate(first.x_h, first.y_h, table_z + top - delta, ell)
        pressed = perceive(frame).h
        deflection = top - pressed
        if deflection >= threshold:
            band = max(delta - deflection, 0.0)
            force = float(force_model.predict(ell, band))
            return PalpationReading(delta, deflection, force, force / (deflection * 1e3))
    raise DataError(
        f"palpation: no deflection of {threshold * 1e3:.1f} mm seen by {max_depth * 1e3:.0f} mm of press; "
        "the dough is stiffer than the band can probe (raise palpation.max_depth or ell)"
    )


def estimate_stiffness(
    backend: Backend,
    force_model: ForceModel,
    perceive: Callable[[DepthFrame], DoughState],
    seeds: list[int],
    *,
    ell: float,
    step: float,
    max_depth: float,
    threshold: float,
    table_z: float = 0.0,
    progress: Callable[[int, int], None] | None = None,
) -> StiffnessEstimate:
    """Palpate one fresh ball per seed and collect the readings. ConfigError before the first ball
    if the backend cannot palpate."""
    require(backend, Palpates, "palpate the dough")
    readings = []
    for i, seed in enumerate(seeds):
        readings.append(
            palpate_once(
                backend,
                force_model,
                perceive,
                seed,
                ell=ell,
                step=step,
                max_depth=max_depth,
                threshold=threshold,
                table_z=table_z,
            )
        )
        if progress is not None:
            progress(i + 1, len(seeds))
    return StiffnessEstimate(tuple(readings))


# ------------------------------------------------------------------------------------ estimates on disk
ESTIMATES_FORMAT = "dough-stiffness-estimates"


def save_estimate(
    path: Path | str, dough: str, estimate: StiffnessEstimate, extra: dict | None = None
) -> Path:
    """Merge one dough's palpation result into the estimates file (one JSON object per dough)."""
    path = Path(path)
    data = read_estimates(path) if path.is_file() else {}
    data[dough] = {
        "mean_n_per_mm": estimate.mean,
        "std_n_per_mm": estimate.std,
        "n": len(estimate.readings),
        "readings": [r.__dict__ for r in estimate.readings],
        **(extra or {}),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, {"format": ESTIMATES_FORMAT, "doughs": data})
    return path


def read_estimates(path: Path | str) -> dict[str, dict]:
    path = Path(path)
    if not path.is_file():
        raise DataError(
            f"{path}: no stiffness estimates yet; palpate first: dough calibrate-stiffness --dough A"
        )
    data = _read_json(path, "a stiffness estimates file", "")
    if (
        not isinstance(data, dict)
        or data.get("format") != ESTIMATES_FORMAT
        or not isinstance(data.get("doughs"), dict)
    ):
        raise DataError(f"{path}: not a stiffness estimates file (format {ESTIMATES_FORMAT!r})")
    return data["doughs"]


def estimated_stiffness(path: Path | str, dough: str) -> float:
    """The palpated mean stiffness (N/mm) of `dough`; DataError naming the command that makes it."""
    entry = read_estimates(path).get(dough)
    if entry is not None and not isinstance(entry, dict):
        raise DataError(
            f"{path}: dough {dough}: expected an object with mean_n_per_mm, got {short_repr(entry)}"
        )
    if entry is None:
        raise DataError(
            f"{path}: dough {dough} was never palpated; run dough calibrate-stiffness --dough {dough}"
        )
    value = entry.get("mean_n_per_mm")
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise DataError(
            f"{path}: dough {dough}: mean_n_per_mm must be a positive number, got {short_repr(value)}"
        )
    return float(value)


# ------------------------------------------------------------------------------------ workflows
def seeds_for(seed: int, n: int) -> list[int]:
    """n reset seeds derived from one (SeedSequence children), so repeats are independent balls."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


def calibrate_force_model(
    backend: PressesIndenter,
    ells: list[float],
    deltas: list[float],
    repeats: int,
    out_dir: Path | str,
    progress: Callable[[int, int], None] | None = None,
    manifest: dict | None = None,
) -> tuple[ForceModel, Path, Path]:
    """Measure the grid, write force_data.csv, fit and write force_model.json (in out_dir)."""
    out_dir = Path(out_dir)
    df = measure_force_data(backend, list(ells), list(deltas), repeats, progress)
    data_path = write_force_data(out_dir / "force_data.csv", df)
    model = ForceModel().fit(df["ell"], df["delta"], df["force"])
    model_path = model.save(out_dir / "force_model.json", {"manifest": manifest or {}})
    return model, data_path, model_path


def fit_force_model(
    cfg: CalibrationConfig,
    dough: DoughConfig,
    out_dir: Path | str,
    progress: Callable[[int, int], None] | None = None,
    manifest: dict | None = None,
) -> tuple[ForceModel, Path, Path]:
    """`calibrate_force_model` on the calibration config's backend and grid (the indenter needs no
    dough, but a world is built around one: `dough`)."""
    grid = cfg.force
    with make_backend(cfg.backend, dough, cfg.bounds, cfg.workspace) as backend:
        return calibrate_force_model(
            backend, grid.ells, grid.deltas, grid.repeats, out_dir, progress=progress, manifest=manifest
        )


def palpate_and_save(
    cfg: CalibrationConfig,
    dough: DoughConfig,
    force_model: ForceModel,
    out_dir: Path | str,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[StiffnessEstimate, Path]:
    """Palpate `dough` (`palpate_dough`, perception fitting each frame) and merge the estimate into
    OUT_DIR/stiffness.json; returns it and the file."""
    estimate = palpate_dough(cfg, dough, force_model, extract_state, progress)
    extra = {"configured_n_per_mm": dough.stiffness_n_per_mm}
    return estimate, save_estimate(Path(out_dir) / "stiffness.json", dough.name, estimate, extra)


def palpate_dough(
    cfg: CalibrationConfig,
    dough: DoughConfig,
    force_model: ForceModel,
    perceive: Callable[[DepthFrame], DoughState],
    progress: Callable[[int, int], None] | None = None,
) -> StiffnessEstimate:
    """The calibration config's palpation protocol on fresh balls of `dough`."""
    p = cfg.palpation
    with make_backend(cfg.backend, dough, cfg.bounds, cfg.workspace) as backend:
        return estimate_stiffness(
            backend, force_model, perceive, seeds_for(p.seed, p.repeats), ell=p.ell, step=p.step,
            max_depth=p.max_depth, threshold=p.threshold, table_z=cfg.workspace.table_z, progress=progress,
        )  # fmt: skip


def load_calibration_config(
    configs_dir: Path | str, path: Path | str | None = None, overrides=()
) -> CalibrationConfig:
    """CONFIGS/calibration.yaml (or `path`) with its bounds/workspace references resolved."""
    from .config.project import load_composed, resolve_config
    from .config.rig import ActionBounds, WorkspaceConfig

    source = Path(path) if path is not None else resolve_config("top", "calibration", configs_dir)
    return load_composed(
        CalibrationConfig,
        source,
        configs_dir=Path(configs_dir),
        references={"bounds": ("top", ActionBounds), "workspace": ("top", WorkspaceConfig)},
        overrides=tuple(overrides or ()),
    )
