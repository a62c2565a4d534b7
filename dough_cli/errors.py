"""Error hierarchy: every error a user can cause maps to one exit code.

The CLI catches `DoughError`, prints its one-line message and exits with `exit_code`;
anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class DoughError(Exception):
    """Base of every user-facing error. The message is one line: what, where, how to fix."""

    exit_code = 1


class ConfigError(DoughError):
    """A YAML file, a field or a `--set` override is missing or invalid."""

    exit_code = 2


class DataError(DoughError):
    """A recorded session, CSV, model or calibration file is missing or malformed."""

    exit_code = 3


class PerceptionError(DoughError):
    """A depth frame holds no dough (empty scene, dough out of view, no table)."""

    exit_code = 4


class ActionError(DoughError):
    """An action lies outside the bounds the current state allows; nothing was moved."""

    exit_code = 5


class SafetyError(DoughError):
    """A motion would leave the configured workspace envelope; nothing was moved."""

    exit_code = 6


class HardwareError(DoughError):
    """The rig (arm, gripper, camera, force sensor) could not be reached or reported a fault."""

    exit_code = 7


class OutOfOrderError(DoughError):
    """A backend or environment was used out of order: closed, not reset yet, or stepped after its
    episode ended. Nothing was moved."""

    exit_code = 1


class ReplayDivergenceError(DoughError):
    """A replayed session was asked for an action it did not record."""

    exit_code = 8


EXIT_CODES: dict[str, int] = {
    cls.__name__: cls.exit_code
    for cls in (
        DoughError,
        ConfigError,
        DataError,
        PerceptionError,
        ActionError,
        SafetyError,
        OutOfOrderError,
        HardwareError,
        ReplayDivergenceError,
    )
}
