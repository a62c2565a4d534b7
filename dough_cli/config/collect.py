"""The random-exploration protocol (`dough collect`): which dough, which world, how many rolls, when to
restart, which frames to keep. A `CollectConfig` is fully resolved: the dough, bounds and workspace
are inline, so the copy stored with a session is enough to repeat or resume it."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, model_validator

from ..recording.schema import MAX_FRAME_SIDE_PX
from ..units import to_inches
from .backend import BackendConfig, SimBackendConfig
from .base import Count, Frozen, Metres, Seed, Share
from .dough import DoughConfig
from .project import load_composed
from .rig import RIG_REFERENCES, ActionBounds, WorkspaceConfig, rig_problem

# Caps on what one session may ask for (a typo such as rolls_per_init=100000000 must not start a
# collect that fills the disk with frames).
MAX_INITIALISATIONS = 1000
MAX_ROLLS_PER_INIT = 10_000
MAX_TRANSITIONS = 100_000  # about 35 min of simulated rolls; the paper's sessions hold 600


class ProgressRule(Frozen):
    """The paper restarted "once rate of progress (dough-lengthening) appeared to diminish
    substantially". Made concrete relative to the ball's own start, so that one rule serves a soft
    and a stiff dough: after each roll past the first `window`, restart when l grew over the last
    `window` rolls by less than `min_share` of what it grew over the ball's first `window` rolls."""

    window: Count = Field(10, le=MAX_ROLLS_PER_INIT, description="rolls over which the gain in l is measured")
    min_share: Share = Field(
        0.1, description="restart when the last window's gain falls below this share of the first window's"
    )


class RestartRule(Frozen):
    """When a ball ends before its `rolls_per_init`: where it physically must (`max_length`, and the
    environment's no_action and left_workspace), and, only if asked for, when its progress
    diminishes (`progress`)."""

    max_length: Metres | None = Field(0.3048, description="restart once l exceeds this (m); null: no limit")
    progress: ProgressRule | None = Field(
        None, description="restart once progress diminishes (ProgressRule); null: roll every ball to the end"
    )


class ProtocolConfig(Frozen):
    """A session rolls `initialisations` fresh balls, each for `rolls_per_init` random rolls unless
    it ends early (`restart`; every ending is counted in episodes.csv). A ball that ends early is not
    made up for by another: the session holds what the balls gave, at most `total` transitions."""

    initialisations: Count = Field(
        ..., le=MAX_INITIALISATIONS, description=f"fresh balls to roll (at most {MAX_INITIALISATIONS})"
    )
    rolls_per_init: Count = Field(
        ...,
        le=MAX_ROLLS_PER_INIT,
        description=f"most rolls from one ball (at most {MAX_ROLLS_PER_INIT}; the paper rolled 150 on A, 100 "
        "on C)",
    )
    restart: RestartRule = Field(default_factory=RestartRule)

    @property
    def total(self) -> int:
        """Transitions the session holds when no ball ends early."""
        return self.initialisations * self.rolls_per_init

    @model_validator(mode="after")
    def _total_is_bounded(self) -> ProtocolConfig:
        if self.total > MAX_TRANSITIONS:
            raise ValueError(
                f"initialisations x rolls_per_init = {self.total} transitions; at most {MAX_TRANSITIONS} "
                "(the paper used 600; this many is half an hour of simulation and 2 GB of frames)"
            )
        return self


class FramePolicy(Frozen):
    """Which depth frames a session keeps. Frame k of an initialisation is the one its k-th state was
    perceived from (k = 0: the fresh ball)."""

    every: int = Field(
        1,
        ge=0,
        le=MAX_ROLLS_PER_INIT,
        description="keep frames whose index is a multiple of this; 0 keeps none",
    )
    crop: bool = Field(True, description="cut each frame to the dough's pixels plus margin_px")
    margin_px: int = Field(
        24, ge=0, le=MAX_FRAME_SIDE_PX, description="pixels of table kept around the dough's pixels"
    )


class CollectConfig(Frozen):
    """Everything one `dough collect` session depends on."""

    dough: DoughConfig
    bounds: ActionBounds = Field(default_factory=ActionBounds)
    workspace: WorkspaceConfig = Field(default_factory=WorkspaceConfig)
    backend: BackendConfig = Field(default_factory=SimBackendConfig)
    seed: Seed = Field(0, description="the session seed; initialisations get SeedSequence children")
    protocol: ProtocolConfig
    frames: FramePolicy = Field(default_factory=FramePolicy)

    @model_validator(mode="after")
    def _rig_fits(self) -> CollectConfig:
        problem = rig_problem(self.bounds, self.workspace, self.dough.ball_diameter_m)
        if problem is not None:
            raise ValueError(f"{problem} (dough {self.dough.name})")
        return self

    @model_validator(mode="after")
    def _ball_can_roll(self) -> CollectConfig:
        # A fresh ball is already as long as it is across: a limit no longer ends every ball before
        # its first roll, and the session holds no transition.
        limit, ball = self.protocol.restart.max_length, self.dough.ball_diameter_m
        if limit is not None and limit <= ball:
            raise ValueError(
                f"protocol.restart.max_length: {limit * 1e3:.4g} mm ({to_inches(limit):.4g} in) is not "
                f"longer than a fresh ball of dough {self.dough.name} ({ball * 1e3:.1f} mm across): every "
                "ball would end too_long before its first roll; give a longer length, or null for no limit"
            )
        return self


# Fields a collect file may give by name ("A" -> configs/doughs/A.yaml, "actions" -> configs/actions.yaml)
# or by path ("my/dough.yaml") instead of inline: field -> (kind, model).
COLLECT_REFERENCES = {"dough": ("doughs", DoughConfig), **RIG_REFERENCES}


def load_collect_config(
    path: Path | str,
    *,
    configs_dir: Path | str = "configs",
    overrides: list[str] | tuple[str, ...] = (),
    options: list[str] | tuple[str, ...] = (),
) -> CollectConfig:
    """Load a collect file, resolve its `dough`, `bounds` and `workspace` references against
    `configs_dir`, and apply `--set key.path=value` overrides (also into the referenced files, e.g.
    `dough.material.yield_strain=0.04`), after the `options` of the command (`dough=A` for --dough A,
    not called --set in errors). Errors name the file and the field."""
    return load_composed(
        CollectConfig, path, configs_dir=configs_dir, references=COLLECT_REFERENCES, overrides=overrides,
        options=options,
    )  # fmt: skip
