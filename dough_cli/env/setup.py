"""The one episode set-up: a backend, the rules of an episode and, for `gym.make`, the configs.

`make_env` is what `collect`, `roll` and `compare` build their environment with;
`make_roll_env` is the factory behind `gym.make("dough/Roll-v0", dough="A", goal="6in")`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..backends import Backend, make_backend
from ..config import ActionBounds, BackendConfig, DoughConfig, SimBackendConfig, WorkspaceConfig
from ..config.collect import RestartRule
from ..config.planning import RollConfig
from ..config.project import load_named
from ..geometry import goal_state
from ..perception.features import Perceiver
from ..units import parse_length
from .roll_env import DoughRollEnv


def make_env(
    backend: BackendConfig | Backend,
    dough: DoughConfig,
    bounds: ActionBounds,
    workspace: WorkspaceConfig,
    *,
    goal_length: float | None = None,
    roll: RollConfig | None = None,
    max_steps: int | None = None,
    restart: RestartRule | None = None,
    true_state: bool = False,
    perceiver: Callable[[], Perceiver] = Perceiver,
) -> DoughRollEnv:
    """An environment over `backend` (a config, built here, or a backend already built) for
    `dough`: towards a goal cylinder of `goal_length` (m) and the dough's volume with `roll`'s
    epsilon, step cap and overshoot rule, or, without a goal, exploration capped at `max_steps`
    with `restart`'s early endings."""
    roll = roll or RollConfig()
    world = backend if isinstance(backend, Backend) else make_backend(backend, dough, bounds, workspace)
    goal = None if goal_length is None else goal_state(goal_length, dough.volume_m3)
    return DoughRollEnv(
        world, bounds, workspace, goal=goal, epsilon=roll.epsilon,
        max_steps=max_steps if max_steps is not None else roll.max_steps,
        stop_on_overshoot=roll.stop_on_overshoot, restart=restart, true_state=true_state,
        perceiver=perceiver,
    )  # fmt: skip


def make_roll_env(
    dough: str = "A",
    goal: str | float = "6in",
    backend: BackendConfig | str | Path | None = None,
    configs: str | Path = "configs",
    roll: str | Path = "default",
    true_state: bool = True,
) -> DoughRollEnv:
    """`gym.make("dough/Roll-v0", ...)`: dough `dough` (CONFIGS/doughs/NAME.yaml), a goal length
    with a unit ("6in", "15cm") or in metres, the simulator unless `backend` (a backend config or
    a YAML file of one), the action bounds and workspace of CONFIGS, the epsilon and step cap of
    CONFIGS/roll/ROLL.yaml. `info["sim_true_state"]` carries the simulator's ground truth."""
    configs = Path(configs)
    goal_length = parse_length(goal, "goal") if isinstance(goal, str) else float(goal)
    if backend is None:
        backend_cfg: BackendConfig = SimBackendConfig()
    elif isinstance(backend, str | Path):
        backend_cfg = load_named(BackendConfig, "backends", backend, configs)
    else:
        backend_cfg = backend
    return make_env(
        backend_cfg, load_named(DoughConfig, "doughs", dough, configs),
        load_named(ActionBounds, "top", "actions", configs),
        load_named(WorkspaceConfig, "top", "workspace", configs), goal_length=goal_length,
        roll=load_named(RollConfig, "roll", roll, configs), true_state=true_state,
    )  # fmt: skip
