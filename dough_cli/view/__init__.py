"""A recorded session in the Rerun viewer: what the robot saw and did at every step (`scene` lists
the entities). `session` reads a session folder into steps (no Rerun needed), `scene` logs them,
`output` writes them to an .rrd file or sends them to a viewer. Rerun is the optional `viz` extra:
only `scene` and `output` use it, through the module `output.import_rerun` hands them."""

from .output import (
    INSTALL,
    NO_DISPLAY,
    RECORDING_FILE,
    VIEW_MODES,
    Shown,
    check_view_mode,
    has_display,
    import_rerun,
    save_view,
    show_run,
    spawn_view,
    view_session,
)
from .scene import TIMELINE
from .session import SessionView, ViewStep, read_session_view

__all__ = [
    "INSTALL",
    "NO_DISPLAY",
    "RECORDING_FILE",
    "VIEW_MODES",
    "TIMELINE",
    "SessionView",
    "Shown",
    "check_view_mode",
    "ViewStep",
    "has_display",
    "import_rerun",
    "read_session_view",
    "save_view",
    "show_run",
    "spawn_view",
    "view_session",
]
