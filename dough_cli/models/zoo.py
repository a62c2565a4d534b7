"""The zoo's names: build a model by its name (`dough train --model`), name a model, and load any
model file, dispatching on its `kind`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .ensemble import BASES, MEMBER_KINDS, BootstrapEnsemble, member_from_dict
from .io import read_model_file
from .poly import PolynomialDynamics

MODEL_KINDS = ("poly2", "poly3", "gp", "mlp", "ensemble")


def make_model(name: str, seed: int = 0):
    """An unfitted model of zoo name `name` (see MODEL_KINDS; `ensemble-<base>` for another base)."""
    if name in BASES:
        return BASES[name](seed)
    if name == "ensemble" or name.startswith("ensemble-"):
        base = name.partition("-")[2] or "poly2"
        if base not in BASES:
            raise ConfigError(f"model {name!r}: an ensemble's base must be one of {', '.join(BASES)}")
        return BootstrapEnsemble(base=base, seed=seed)
    raise ConfigError(f"model {name!r} is not known; use one of {', '.join(MODEL_KINDS)} (or all)")


def model_name(model) -> str:
    """The zoo name of a fitted or unfitted model."""
    if isinstance(model, PolynomialDynamics):
        return f"poly{model.degree}"
    if isinstance(model, BootstrapEnsemble):
        return "ensemble" if model.base == "poly2" else f"ensemble-{model.base}"
    return model.kind


def load_model_with_record(path: Path | str) -> tuple[Any, dict]:
    """(model, its file's `training` record: {dough, rows} where `dough train` wrote one, else {})."""
    data = read_model_file(Path(path))
    model = member_from_dict(data, str(path), {**MEMBER_KINDS, "ensemble": BootstrapEnsemble})
    record = data.get("training") if isinstance(data, dict) else None
    return model, record if isinstance(record, dict) else {}


def load_model(path: Path | str):
    """Any saved zoo model (kind polynomial, gp, mlp or ensemble). DataError for a bad file."""
    return load_model_with_record(path)[0]
