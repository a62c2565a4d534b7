"""Palpation (paper Sec. IV-G): press the band onto the dough from above at increasing depth until
the camera sees the dough's top deflect by at least `threshold`. The band is then stretched by
(delta - deflection) (the hand went down by delta, the dough gave way by the deflection), so the
force it applies is h(ell, delta - deflection); the proxy stiffness is that force over the
deflection, in N/mm. The estimates live in stiffness.json."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..backends import Backend, Palpates, make_backend, require
from ..config.calibration import CalibrationConfig
from ..config.dough import DoughConfig
from ..errors import DataError
from ..perception.features import extract_state
from ..runs import write_json_atomic
from ..types import DepthFrame, DoughState
from ..units import short_repr
from .force import ForceModel, calibrate_command, read_json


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


def palpate_once(backend: Backend, force_model: ForceModel, perceive: Callable[[DepthFrame], DoughState],
                 seed: int, *, ell: float, step: float, max_depth: float, threshold: float,
                 table_z: float = 0.0) -> PalpationReading:  # fmt: skip
    """Palpate a fresh ball at its perceived highest point: press deeper by `step` until the
    perceived top is `threshold` lower than before the first press (all m; `table_z` places the
    fingertips in the world)."""
    first = perceive(backend.reset(seed))
    top = first.h
    deepest = min(max_depth, top)  # a press of `top` puts the fingertips on the table
    delta = 0.0
    while delta + step <= deepest + 1e-12:
        delta += step
        frame = backend.palpate(first.x_h, first.y_h, table_z + max(top - delta, 0.0), ell)
        pressed = perceive(frame).h
        deflection = top - pressed
        if deflection >= threshold:
            band = max(delta - deflection, 0.0)
            force = float(force_model.predict(ell, band))
            return PalpationReading(delta, deflection, force, force / (deflection * 1e3))
    if deepest < max_depth:
        raise DataError(
            f"palpation: no deflection of {threshold * 1e3:.1f} mm seen by {deepest * 1e3:.0f} mm of press, "
            "where the fingertips reach the table; the dough is stiffer than the band can probe (lower "
            "palpation.threshold or raise palpation.ell)"
        )
    raise DataError(
        f"palpation: no deflection of {threshold * 1e3:.1f} mm seen by {max_depth * 1e3:.0f} mm of press; "
        "the dough is stiffer than the band can probe (raise palpation.max_depth or ell)"
    )


# ------------------------------------------------------------------------------------ estimates on disk
ESTIMATES_FORMAT = "dough-stiffness-estimates"


def save_estimate(path: Path | str, dough: str, estimate: StiffnessEstimate) -> Path:
    """Merge one dough's palpation result into the estimates file (one JSON object per dough)."""
    path = Path(path)
    data = read_estimates(path) if path.is_file() else {}
    data[dough] = {
        "mean_n_per_mm": estimate.mean,
        "std_n_per_mm": estimate.std,
        "n": len(estimate.readings),
        "readings": [r.__dict__ for r in estimate.readings],
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, {"format": ESTIMATES_FORMAT, "doughs": data})
    return path


def read_estimates(path: Path | str) -> dict[str, dict]:
    path = Path(path)
    if not path.is_file():
        raise DataError(
            f"{path}: no stiffness estimates yet; palpate first: {calibrate_command('--dough A', path)}"
        )
    data = read_json(path, "a stiffness estimates file", "")
    if not (isinstance(data, dict) and data.get("format") == ESTIMATES_FORMAT
            and isinstance(data.get("doughs"), dict)):  # fmt: skip
        raise DataError(f"{path}: not a stiffness estimates file (format {ESTIMATES_FORMAT!r})")
    return data["doughs"]


def estimated_stiffness(path: Path | str, dough: str) -> float:
    """The palpated mean stiffness (N/mm) of `dough`; DataError naming the command that makes it."""
    return _checked(path, read_estimates(path), dough, ("mean_n_per_mm",))[0]


def palpation_summary(path: Path | str, estimates: dict, dough: str) -> tuple[float, float, int]:
    """(mean, std in N/mm, palpations) of `dough` in `estimates`, read from `path`; DataError naming
    the file, the dough, the field and the command that makes it."""
    mean, std, n = _checked(path, estimates, dough, ("mean_n_per_mm", "std_n_per_mm", "n"))
    return mean, std, int(n)


# What each field of a dough's estimate must hold: (test, what the message says it must be).
_ESTIMATE_FIELDS = {
    "mean_n_per_mm": (lambda v: math.isfinite(v) and v > 0, "a positive number"),
    "std_n_per_mm": (lambda v: math.isfinite(v) and v >= 0, "a number of at least 0"),
    "n": (lambda v: isinstance(v, int) and v >= 1, "a count of at least 1"),
}


def _checked(path: Path | str, estimates: dict, dough: str, fields: tuple[str, ...]) -> list[float]:
    entry = estimates.get(dough)
    where = f"{path}: dough {dough}"
    again = f"; palpate it again: {calibrate_command(f'--dough {dough}', path)}"
    if entry is None:
        raise DataError(f"{where} was never palpated; run {calibrate_command(f'--dough {dough}', path)}")
    if not isinstance(entry, dict):
        raise DataError(f"{where}: expected an object with mean_n_per_mm, got {short_repr(entry)}{again}")
    values = []
    for name in fields:
        value = entry.get(name)
        ok, want = _ESTIMATE_FIELDS[name]
        try:
            good = isinstance(value, int | float) and not isinstance(value, bool) and ok(value)
        except OverflowError:  # an integer beyond every float
            good = False
        if not good:
            raise DataError(f"{where}: {name} must be {want}, got {short_repr(value)}{again}")
        values.append(float(value) if name != "n" else value)
    return values


def palpate_and_save(cfg: CalibrationConfig, dough: DoughConfig, force_model: ForceModel, out_dir: Path | str,
                     progress: Callable[[int, int], None] | None = None,
                     ) -> tuple[StiffnessEstimate, Path]:  # fmt: skip
    """Palpate `dough` (`palpate_dough`, perception fitting each frame) and merge the estimate into
    OUT_DIR/stiffness.json; returns it and the file."""
    path = Path(out_dir) / "stiffness.json"
    if path.is_file():
        read_estimates(path)  # a file the estimate cannot be merged into is refused before the first ball
    estimate = palpate_dough(cfg, dough, force_model, extract_state, progress)
    return estimate, save_estimate(path, dough.name, estimate)


def palpate_dough(cfg: CalibrationConfig, dough: DoughConfig, force_model: ForceModel,
                  perceive: Callable[[DepthFrame], DoughState],
                  progress: Callable[[int, int], None] | None = None) -> StiffnessEstimate:  # fmt: skip
    """The calibration config's palpation protocol: `palpate_once` on one fresh ball of `dough` per
    reset seed, the children of the protocol's seed (`SeedSequence.spawn`), so repeats are
    independent balls. ConfigError before the first ball if the backend cannot palpate."""
    p = cfg.palpation
    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(p.seed).spawn(p.repeats)]
    readings = []
    with make_backend(cfg.backend, dough, cfg.bounds, cfg.workspace) as backend:
        require(backend, Palpates, "palpate the dough")
        for i, seed in enumerate(seeds):
            readings.append(palpate_once(
                backend, force_model, perceive, seed, ell=p.ell, step=p.step, max_depth=p.max_depth,
                threshold=p.threshold, table_z=cfg.workspace.table_z,
            ))  # fmt: skip
            if progress is not None:
                progress(i + 1, len(seeds))
    return StiffnessEstimate(tuple(readings))


def load_calibration_config(
    configs_dir: Path | str, path: Path | str | None = None, overrides=()
) -> CalibrationConfig:
    """CONFIGS/calibration.yaml (or `path`) with its bounds/workspace references resolved."""
    from ..config.project import load_composed, resolve_config
    from ..config.rig import RIG_REFERENCES

    source = Path(path) if path is not None else resolve_config("top", "calibration", configs_dir)
    return load_composed(
        CalibrationConfig, source, configs_dir=Path(configs_dir), references=RIG_REFERENCES,
        overrides=tuple(overrides or ()),
    )  # fmt: skip
