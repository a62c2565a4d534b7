"""`--dry-run`: the rig file with `dry_run` set, for `roll`, `collect` and `calibrate-stiffness`.

A dry run builds the HardwareBackend without connecting to anything (no SDK is imported either):
the simulator (`dry_run_sim`) gives the frames and every step's rig commands are printed after
the same checks as on the rig (backend.py)."""

from __future__ import annotations

from pathlib import Path

from ...config.backend import BackendConfig, HardwareBackendConfig
from ...config.project import load_named
from ...errors import ConfigError

DRY_RUN_FOLDER = "dry-run"  # the sessions of a dry run go under <data or results>/dry-run/


def require_rig(cfg: BackendConfig, refusal: str) -> HardwareBackendConfig:
    """`cfg` if it is a rig file's (kind: hardware); ConfigError `refusal` otherwise."""
    if not isinstance(cfg, HardwareBackendConfig):
        raise ConfigError(refusal)
    return cfg


def load_backend(
    path: str | Path, configs_dir: Path | str = Path("configs"), dry_run: bool = False
) -> BackendConfig:
    """The backend file `path` (a name in CONFIGS/backends/ or a path); with `dry_run` it must be a
    rig file (kind: hardware), returned with `dry_run` set. ConfigError otherwise."""
    cfg = load_named(BackendConfig, "backends", path, configs_dir)
    if not dry_run:
        return cfg
    rig = require_rig(
        cfg,
        f"--dry-run: {path} is kind {cfg.kind}; a dry run needs a rig file (kind: hardware), e.g. "
        "configs/backends/rig.yaml",
    )
    return rig.model_copy(update={"dry_run": True})
