"""The force model F = h(ell, delta) (paper Sec. IV-G, Fig. 5): the band pressed onto a rigid 30 mm
hemispherical indenter on a force sensor over a grid of band lengths ell and indentation depths
delta, the measurements on disk (force_data.csv) and the monotone polynomial fitted to them
(force_model.json)."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..backends import PressesIndenter, make_backend, require
from ..config.calibration import CalibrationConfig
from ..config.dough import DoughConfig
from ..errors import DataError
from ..runs import check_file_size, on_data, write_atomic, write_json_atomic
from ..units import MAX_LENGTH_M, short_repr

MAX_JSON_BYTES = 10 << 20  # force_model.json and stiffness.json are a few KB
MAX_FORCE_CSV_BYTES = 64 << 20  # force_data.csv: 100 x 100 grid points x 100 repeats is ~40 MB


def read_json(path: Path, what: str, fix: str) -> Any:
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


def write_force_data(path: Path | str, df: pd.DataFrame) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [",".join(FORCE_COLUMNS)]
    lines += [f"{r.ell!r},{r.delta!r},{r.force!r},{int(r.repeat)}" for r in df.itertuples()]
    write_atomic(path, "\n".join(lines) + "\n")
    return path


def calibrate_command(flags: str, path: Path | str) -> str:
    """`dough calibrate-stiffness FLAGS` that makes `path`, with --data where it is DATA/calibration/NAME
    of another data folder than the default."""
    path = Path(path)
    data_root = path.parent.parent if path.parent.name == "calibration" else "data"
    return on_data(f"dough calibrate-stiffness {flags}", data_root)


def read_force_data(path: Path | str) -> pd.DataFrame:
    """Read a force CSV, naming the first bad row and column on error."""
    path = Path(path)
    if not path.is_file():
        measure = calibrate_command("--force-model", path)
        raise DataError(f"{path}: no force data; measure it first: {measure}")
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
            where = f"{path}: row {n}, column {col}: {short_repr(raw)}"
            try:
                v = float(raw)
            except ValueError:
                raise DataError(f"{where} is not a number") from None
            if not math.isfinite(v) or (col != "force" and v < 0):
                raise DataError(f"{where} must be finite and non-negative")
            if col in ("ell", "delta") and v > MAX_LENGTH_M:
                raise DataError(f"{where} m is beyond the physical range (0 to {MAX_LENGTH_M:g} m)")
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
        # Repeated presses of one point add no equation: the distinct points must outnumber the terms.
        points = len(np.unique(basis, axis=0))
        if points < len(FORCE_TERMS):
            raise DataError(
                f"force data: {points} distinct (ell, delta) points cannot fit {len(FORCE_TERMS)} terms; "
                "measure more"
            )
        from scipy.optimize import nnls  # slow to import; only fitting the force model needs it

        self.coef_, _ = nnls(basis, force)
        if not np.any(self.coef_ > 0):
            raise DataError(
                "force data: every press read no force (the fitted model is 0 everywhere); check that the "
                "force sensor is connected and zeroed, then measure again"
            )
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

    def save(self, path: Path | str, extra: dict[str, Any] | None = None) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(path, {
            "format": FORCE_FORMAT,
            "terms": [list(t) for t in FORCE_TERMS],
            "ell_ref": self.ell_ref,
            "delta_ref": self.delta_ref,
            "coef": self.coef_.tolist(),
            "rmse_n": self.rmse_,
            "max_abs_error_n": self.max_abs_error_,
            "n_samples": self.n_samples_,
            **(extra or {}),
        })  # fmt: skip
        return path

    @classmethod
    def load(cls, path: Path | str) -> ForceModel:
        path = Path(path)
        if not path.is_file():
            fit = calibrate_command("--force-model", path)
            raise DataError(f"{path}: no force model; fit it first: {fit}")
        data = read_json(path, "a force model", "; refit the force model")
        if not isinstance(data, dict) or data.get("format") != FORCE_FORMAT:
            raise DataError(f"{path}: not a force model (format must be {FORCE_FORMAT!r})")
        terms = data.get("terms", [])
        if terms != [list(t) for t in FORCE_TERMS]:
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
        if not np.any(arr > 0):
            raise DataError(f"{path}: coef are all 0, a model of no force; refit the force model")
        for name, ref in (("ell_ref", model.ell_ref), ("delta_ref", model.delta_ref)):
            if not (math.isfinite(ref) and 0 < ref <= MAX_LENGTH_M):
                raise DataError(
                    f"{path}: {name} must be a length in (0, {MAX_LENGTH_M:g}] m; refit the force model"
                )
        model.coef_, model.rmse_, model.max_abs_error_, model.n_samples_ = arr, rmse, max_abs, n_samples
        return model


def calibrate_force_model(backend: PressesIndenter, ells: list[float], deltas: list[float], repeats: int,
                          out_dir: Path | str, progress: Callable[[int, int], None] | None = None,
                          manifest: dict | None = None) -> tuple[ForceModel, Path, Path]:  # fmt: skip
    """Measure the force (N) at every (ell, delta) of the grid (m), `repeats` times, write
    force_data.csv, fit and write force_model.json (in out_dir). ConfigError before the first press
    if the backend has no indenter."""
    out_dir = Path(out_dir)
    require(backend, PressesIndenter, "press the band onto the force sensor's indenter")
    rows = []
    grid = [(ell, delta) for ell in ells for delta in deltas]
    for r in range(repeats):
        for ell, delta in grid:
            rows.append((ell, delta, float(backend.press_indenter(ell, delta)), r))
            if progress is not None:
                progress(len(rows), len(grid) * repeats)
    df = pd.DataFrame(rows, columns=list(FORCE_COLUMNS))
    # Fitted before anything is written: data the fit refuses must not replace the data of the model on disk.
    model = ForceModel().fit(df["ell"], df["delta"], df["force"])
    data_path = write_force_data(out_dir / "force_data.csv", df)
    model_path = model.save(out_dir / "force_model.json", {"manifest": manifest or {}})
    return model, data_path, model_path


def fit_force_model(cfg: CalibrationConfig, dough: DoughConfig | None, out_dir: Path | str,
                    progress: Callable[[int, int], None] | None = None,
                    manifest: dict | None = None) -> tuple[ForceModel, Path, Path]:  # fmt: skip
    """`calibrate_force_model` on the calibration config's backend and grid. The indenter presses no
    dough: `dough` only names the balls the backend's world would hold, and None (a world without
    one) fits the same model."""
    grid = cfg.force
    with make_backend(cfg.backend, dough, cfg.bounds, cfg.workspace) as backend:
        return calibrate_force_model(
            backend, grid.ells, grid.deltas, grid.repeats, out_dir, progress=progress, manifest=manifest
        )
