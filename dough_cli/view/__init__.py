"""A recorded session in the Rerun viewer: what the robot saw and did at every step (`scene` lists
the entities). `session` reads a session folder into steps (no Rerun needed), `scene` logs them,
`output` writes them to an .rrd file or sends them to a viewer. Rerun is the optional `viz` extra:
only `scene` and `output` use it, through the module `output.import_rerun` hands them."""

from .output import NO_DISPLAY, check_view_mode, has_display, save_view, show_run, view_session
from .session import read_session_view

__all__ = [
    "NO_DISPLAY",
    "check_view_mode",
    "has_display",
    "read_session_view",
    "save_view",
    "show_run",
    "view_session",
]
