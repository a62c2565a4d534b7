"""The one interface between the loop and a world (simulated, recorded, or real), and the optional
capabilities a world may have beyond it.

A backend hands back depth frames, never states: perception runs on every path. Every backend
rolls (`Backend`); palpating the dough (`Palpates`), pressing the band onto the force sensor's
indenter (`PressesIndenter`) and reporting the true state (`RevealsTruth`, the simulator only: for
tests and reports, never for planning) are capabilities a workflow checks with `require` before any
work starts. `make_backend` lives in `factory.py`, above the backends that import this module.
"""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING, Protocol, TypeVar, runtime_checkable

from ..errors import ActionError, ConfigError, OutOfOrderError
from ..planning.base import action_box, feasible_box
from ..types import ActionBoundsBox, DepthFrame, DoughState, RollAction, RollMotion

if TYPE_CHECKING:
    from ..config import ActionBounds, DoughConfig, WorkspaceConfig

T = TypeVar("T")


@runtime_checkable
class Backend(Protocol):
    """reset(seed) starts a fresh dough ball; execute(motion) rolls it and returns the frame after."""

    name: str

    def reset(self, seed: int) -> DepthFrame: ...

    def observe(self) -> DepthFrame: ...

    def execute(self, motion: RollMotion) -> DepthFrame: ...

    def close(self) -> None: ...

    def __enter__(self) -> Backend: ...

    def __exit__(self, *exc) -> None: ...


@runtime_checkable
class Palpates(Protocol):
    """Press the band straight down onto the dough and see it while pressed (paper Sec. IV-G)."""

    def palpate(self, x: float, y: float, z_tip: float, ell: float) -> DepthFrame: ...


@runtime_checkable
class PressesIndenter(Protocol):
    """Press the band `delta` (m) onto the rigid indenter on the force sensor; returns newtons."""

    def press_indenter(self, ell: float, delta: float) -> float: ...


@runtime_checkable
class RevealsTruth(Protocol):
    """Report the true state (the simulator): for tests and reports, never for planning."""

    def ground_truth(self) -> DoughState: ...


class Lifecycle(contextlib.AbstractContextManager):
    """What every backend does alike around its world: `with` closes it, and a closed backend, or
    one asked about its world before reset(seed), raises OutOfOrderError naming it (`name`)."""

    name: str
    dough: DoughConfig | None = None  # the dough reset(seed) places a ball of; None: the indenter alone
    _closed = False
    _before_reset = "has no dough yet"  # what the error says a backend lacks before reset(seed)

    def close(self) -> None:
        self._closed = True

    def __exit__(self, *exc) -> None:
        self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise OutOfOrderError(f"the {self.name} backend is closed; create a new one")

    def _check_dough(self) -> DoughConfig:
        """The dough reset(seed) places a ball of, once the backend is open; ConfigError for one
        built without a dough (dough None: a world for the force sensor's indenter alone)."""
        self._check_open()
        if self.dough is None:
            raise ConfigError(
                f"the {self.name} backend was built without a dough (for the indenter alone); build it "
                "with a DoughConfig to reset a ball"
            )
        return self.dough

    def _started(self, world: T | None) -> T:
        """`world` (what reset(seed) set up: None before it), once the backend is open and reset."""
        self._check_open()
        if world is None:
            raise OutOfOrderError(f"the {self.name} backend {self._before_reset}: call reset(seed) first")
        return world


def require(backend: object, capability: type, purpose: str) -> None:
    """ConfigError, before any work starts, unless `backend` has `capability` (one of the protocols
    above); `purpose` says what the workflow wanted, e.g. "palpate the dough"."""
    if not isinstance(backend, capability):
        name = getattr(backend, "name", type(backend).__name__)
        raise ConfigError(
            f"backend.kind={name} cannot {purpose} (it has no {capability.__name__} capability); use a "
            "backend that has, e.g. kind sim"
        )


def state_bounds(state: DoughState, bounds: ActionBounds) -> ActionBoundsBox:
    """The action box `state` allows: ell in [w, ell_max], delta in [delta_min, h - tip_clearance]."""
    return action_box(state, bounds.ell_max, bounds.delta_min, bounds.tip_clearance)


def check_action(action: RollAction, state: DoughState, bounds: ActionBounds, slack: float = 0.0) -> None:
    """Raise ActionError (before anything moves) unless `action` lies in the state's bounds, or
    within `slack` (m) of them (a replay: perception reads a recorded state again a hair apart)."""
    box = feasible_box(state, bounds.ell_max, bounds.delta_min, bounds.tip_clearance)
    if not box.contains(action, tol=max(1e-9, slack)):
        raise ActionError(
            f"action ell = {action.ell * 1e3:.2f} mm, delta = {action.delta * 1e3:.2f} mm is outside the "
            f"bounds of this state: ell in [{box.ell_lo * 1e3:.2f}, {box.ell_hi * 1e3:.2f}] mm, "
            f"delta in [{box.delta_lo * 1e3:.2f}, {box.delta_hi * 1e3:.2f}] mm"
        )


def roll_motion(
    state: DoughState,
    action: RollAction,
    alpha: int,
    bounds: ActionBounds,
    workspace: WorkspaceConfig,
    slack: float = 0.0,
) -> RollMotion:
    """The paper's roll m(ell, ell, x_h, y_h, z_h - delta), after checking the action's bounds
    (to within `slack`, m; see `check_action`)."""
    if alpha not in (-1, 1):
        raise ActionError(f"alpha must be +1 or -1, got {alpha}")
    check_action(action, state, bounds, slack)
    z_top = workspace.table_z + state.h
    return RollMotion(
        action=action, state=state, x=state.x_h, y=state.y_h, z_tip=z_top - action.delta, alpha=alpha
    )
