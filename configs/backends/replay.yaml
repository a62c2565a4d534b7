# Replay a recorded session (dough_cli.config.backend.ReplayBackendConfig): each roll must be the one
# recorded at that step; the answer is the recorded frame. The session needs every frame (collect
# with --set frames.every=1); `dough replay SESSION` builds this backend itself.
kind: replay
session: data/sim/A/A-paper   # a session folder: transitions.csv, episodes.csv, frames/
