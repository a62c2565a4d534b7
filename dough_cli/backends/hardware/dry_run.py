"""`--backend` and `--dry-run`: the backend file a command runs on, with its `--set backend.…`
fields, and the summary that ends a dry run.

A dry run builds the HardwareBackend without connecting to anything (no SDK is imported either):
the simulator (`dry_run_sim`) gives the frames and every step's rig commands are printed after
the same checks as on the rig (backend.py). `DryRunLog` keeps every plan printed and, at the end,
reduces them to the few numbers an operator checks before the real run: how low the fingertips
go, how near the envelope's faces, how fast, how long, what the gripper and the controller are
sent. Every number is computed from the planned waypoints."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
from pydantic import BaseModel

from ...config.backend import BackendConfig, HardwareBackendConfig
from ...config.base import parse_override
from ...config.project import load_named
from ...errors import ConfigError
from ...recording.schema import DRY_RUN_FOLDER
from ...units import counted, short_repr, short_text
from . import plan as rig_plan
from .plan import RigPlan, pose_text

SHOWN_COMMANDS = 6  # distinct gripper lines written out in the summary; the rest are counted


def output_root(root: Path, backend: BackendConfig, flag: bool) -> Path:
    """Where a command run on `backend` writes: ROOT/dry-run for a dry run, whether --dry-run
    (`flag`), the rig file or `--set backend.dry_run=true` asked for it (simulated frames must never
    land beside a rig's real sessions and calibration), else ROOT."""
    dry = flag or (isinstance(backend, HardwareBackendConfig) and backend.dry_run)
    return root / DRY_RUN_FOLDER if dry else root


def require_rig(cfg: BackendConfig, refusal: str) -> HardwareBackendConfig:
    """`cfg` if it is a rig file's (kind: hardware); ConfigError `refusal` otherwise."""
    if not isinstance(cfg, HardwareBackendConfig):
        raise ConfigError(refusal)
    return cfg


def _without_prefix(text: str) -> str:
    """`hardware.arm.host=x` -> `arm.host=x`: the override with its first key dropped."""
    return text.strip().split(".", 1)[1]


def check_rig_overrides(overrides: list[str] | tuple[str, ...] | None) -> list[str]:
    """The `--set`s of a `dough rig` command, where the rig file is the config itself: ConfigError for
    a field written with a `backend.` or `hardware.` prefix, which names the path without it."""
    overrides = list(overrides or ())
    for text in overrides:
        parts = parse_override(text)[0]
        if parts[0] in ("backend", "hardware") and len(parts) > 1:
            fixed = short_text(_without_prefix(text), 200)
            raise ConfigError(
                f"--set {short_repr(text)}: on dough rig the rig file is the config itself, so its fields "
                f"have no prefix: write --set {fixed} (backend.{fixed} is for a rig file given as --backend "
                "to another command)"
            )
    return overrides


def load_backend(
    path: str | Path | BackendConfig,
    configs_dir: Path | str = Path("configs"),
    dry_run: bool = False,
    overrides: list[str] | tuple[str, ...] = (),
) -> BackendConfig:
    """The backend file `path` (a name in CONFIGS/backends/ or a path) with `overrides` in its own
    terms (`arm.roll_speed=0.01`), or a backend config `resolve_backend` already loaded, as it is.
    With `dry_run` it must be a rig file (kind: hardware), returned with `dry_run` set.
    ConfigError otherwise."""
    if isinstance(path, BaseModel):
        if overrides:
            raise ValueError("overrides are applied while a backend file is read, not to a loaded one")
        cfg, name = path, "the backend"
    else:
        cfg, name = load_named(BackendConfig, "backends", path, configs_dir, tuple(overrides)), str(path)
    if not dry_run:
        return cfg
    rig = require_rig(
        cfg,
        f"--dry-run: {name} is kind {cfg.kind}; a dry run needs a rig file (kind: hardware), e.g. "
        "configs/backends/rig.yaml",
    )
    return rig.model_copy(update={"dry_run": True})


def resolve_backend(
    backend: str | Path | None,
    overrides: list[str] | tuple[str, ...] | None,
    configs_dir: Path | str,
    dry_run: bool,
    own: type[BaseModel],
) -> tuple[BackendConfig | None, list[str]]:
    """A command's `--backend` and `--set`: (the backend file with every `backend.…` override
    applied to it, after it replaced the config's backend; the other overrides, for the command's
    own config `own`). Without --backend: (None, every override), which the command's config
    takes (its own `backend` field included, if it has one).

    ConfigError, one line naming the field and the fix, for `backend.…` where `own` has no backend
    to edit, for `--set backend=…` beside --backend, and for a field of the backend file given
    without `backend.` (`arm.roll_speed=0.01` for a rig: write `backend.arm.roll_speed=0.01`) or
    with `hardware.` in its place."""
    overrides = list(overrides or ())
    parsed = [(text, parse_override(text)[0]) for text in overrides]
    for text, parts in parsed:
        if parts[0] == "hardware" and len(parts) > 1 and "hardware" not in own.model_fields:
            fixed = short_text("backend." + _without_prefix(text), 200)
            rig = "" if backend is not None else "give the rig file with --backend rig and "
            raise ConfigError(
                f"--set {short_repr(text)}: a field of the backend file is set as backend.FIELD=VALUE; "
                f"{rig}write --set {fixed}"
            )
    if backend is None:
        for text, parts in parsed:
            if parts[0] == "backend" and "backend" not in own.model_fields:
                raise ConfigError(
                    f"--set {short_repr(text)}: there is no backend file to set it in; give one with "
                    "--backend (e.g. --backend rig), then set its fields as backend.FIELD=VALUE"
                )
        return None, overrides
    own_set: list[str] = []
    backend_set: list[str] = []
    for text, parts in parsed:
        if parts[0] != "backend":
            own_set.append(text)
        elif len(parts) == 1:
            raise ConfigError(
                f"--set {short_repr(text)}: --backend {short_text(str(backend), 200)} already chooses "
                "the backend; drop one of the two (a field of it is set as backend.FIELD=VALUE)"
            )
        else:
            key, _, value = text.partition("=")
            backend_set.append(f"{key.strip().split('.', 1)[1]}={value}")
    cfg = load_backend(backend, configs_dir, dry_run, backend_set)
    for text, parts in parsed:
        first = parts[0]
        if first not in own.model_fields and first in type(cfg).model_fields and first != "kind":
            raise ConfigError(
                f"--set {short_repr(text)}: {short_text(first, 40)} is a field of the backend file "
                f"{short_text(str(backend), 200)}; write --set {short_text('backend.' + text.strip(), 200)}"
            )
    return cfg, own_set


# ---------------------------------------------------------------------------------- the summary


def _mm(metres: float) -> str:
    return f"{metres * 1e3:.1f} mm"


def _span(values: list[float], unit: str, digits: int) -> str:
    """The range of `values` as "0.401-0.412 m", or "0.412 m" where they agree to `digits`."""
    lo, hi = (f"{v:.{digits}f}" for v in (min(values), max(values)))
    return f"{lo} {unit}" if lo == hi else f"{lo}-{hi} {unit}"


class DryRunLog:
    """The plans a dry run printed, each with the TCP pose it started from; `summary()` reduces
    them to about ten lines. `table_z` (m) and `tip_clearance` (m) are the run's."""

    def __init__(self, cfg: HardwareBackendConfig, table_z: float, tip_clearance: float) -> None:
        self.cfg, self.table_z, self.tip_clearance = cfg, table_z, tip_clearance
        self._steps: list[tuple[np.ndarray, RigPlan]] = []

    def add(self, start, plan: RigPlan) -> None:
        """Keep `plan`, sent from the TCP pose `start` (6,)."""
        self._steps.append((np.array(start, dtype=float), plan))

    def summary(self) -> list[str]:
        """The lines that end a dry run (without a "dry run:" prefix)."""
        if not self._steps:
            return ["summary: no step was planned"]
        start = self._steps[0][0]
        arm = self.cfg.arm
        parked = np.allclose(start[:3], arm.park, atol=1e-9)
        lines = [
            f"summary: {counted(len(self._steps), 'step')} planned from the assumed start pose "
            f"{pose_text(start)}" + (" (arm.park)" if parked else "") + "; on the rig, from where the arm is",
            self._lowest(),
            self._envelope(),
            self._speeds(),
            *self._per_kind(),
            self._gripper(),
            f"controller: setTcp {pose_text(arm.tcp)}, setPayload {arm.payload_kg:.3f} kg at "
            f"{pose_text(arm.payload_cog, 3)} m (flange frame); isPoseWithinSafetyLimits: on the rig only",
        ]
        return [lines[0], *(f"  {line}" for line in lines[1:])]

    def _points(self) -> list[tuple[str, np.ndarray]]:
        """(where, TCP position) of the assumed start and of every waypoint."""
        points = [("start", self._steps[0][0][:3])]
        for _, plan in self._steps:
            points.extend((f"{plan.kind} {w.label}", w.position) for w in plan.waypoints)
        return points

    def _lowest(self) -> str:
        # the moves are straight lines between the points: the lowest point of the path is one of them
        where, point = min(self._points(), key=lambda p: p[1][2])
        height = float(point[2]) - self.table_z
        spare = height - self.tip_clearance
        return (
            f"fingertips: lowest {_mm(height)} above the table ({where}); tip clearance "
            f"{_mm(self.tip_clearance)}, {_mm(spare)} to spare"
        )

    def _envelope(self) -> str:
        env = self.cfg.envelope
        points = self._points()
        where, xyz = [w for w, _ in points], np.array([p for _, p in points])
        faces = []
        for axis, (lo, hi) in enumerate((env.x, env.y, env.z)):
            for side, gaps in (("-", xyz[:, axis] - lo), ("+", hi - xyz[:, axis])):
                i = int(np.argmin(gaps))
                faces.append(f"{'xyz'[axis]}{side} {_mm(float(gaps[i]))} ({where[i]})")
        return "envelope, closest to each face: " + ", ".join(faces)

    def _speeds(self) -> str:
        peaks: dict[str, float] = {}
        accelerations: dict[str, float] = {}
        for start, plan in self._steps:
            for w, length in rig_plan.segments(start, plan):
                if length <= 0.0:
                    continue
                kind = rig_plan.move_kind(w.label)
                _, peak = rig_plan.move_profile(length, w.speed, w.acceleration)
                peaks[kind] = max(peaks.get(kind, 0.0), peak)
                accelerations[kind] = max(accelerations.get(kind, 0.0), w.acceleration)
        shown = [f"{k} {peaks[k]:.3f} m/s at {accelerations[k]:.2f} m/s^2" for k in peaks]
        return "top speed and acceleration: " + (", ".join(shown) or "no move")

    def _per_kind(self) -> list[str]:
        """Per kind of step: how many, each one's path length, expected time and slow (press speed)
        stretches; the time of a move is its trapezoidal profile (plan.move_profile)."""
        found: dict[str, list[tuple[float, float, float]]] = {}
        for start, plan in self._steps:
            length = seconds = slowest = 0.0
            for w, d in rig_plan.segments(start, plan):
                length += d
                seconds += rig_plan.move_profile(d, w.speed, w.acceleration)[0]
                if rig_plan.move_kind(w.label) == "press":
                    slowest = max(slowest, d)
            found.setdefault(plan.kind, []).append((length, seconds, slowest))
        lines = []
        for kind, rows in found.items():
            lengths, times, slow = zip(*rows, strict=True)
            line = (
                f"{kind} x{len(rows)}: path {_span(lengths, 'm', 3)} and {_span(times, 's', 1)} "
                f"expected each ({sum(times):.1f} s in all)"
            )
            if max(slow) > 0.0:
                line += f"; longest press-speed move {_mm(max(slow))}"
            lines.append(line)
        return lines

    def _gripper(self) -> str:
        counts = Counter(
            rig_plan.gripper_command(plan.gripper_position, self.cfg.gripper)
            for _, plan in self._steps
            if plan.gripper_position >= 0
        )
        if not counts:
            return "gripper: no command"
        shown = [f"{line} (x{n})" for line, n in list(counts.items())[:SHOWN_COMMANDS]]
        more = len(counts) - len(shown)
        return (
            f"gripper, {counted(sum(counts.values()), 'command')}: "
            + "; ".join(shown)
            + (f"; and {more} more distinct" if more else "")
        )
