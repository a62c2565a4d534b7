# Action bounds of the elastic hand (dough_cli.config.rig.ActionBounds). Metres.
# The state narrows them further: ell in [w, ell_max], delta in [delta_min, h - tip_clearance]
# (paper Sec. IV-C: delta <= h; docs/method.md says why the fingertips keep a clearance).
ell_max: 0.08     # longest band = the gripper's throw (80 mm); at most its 85 mm stroke, shorter than the workspace
delta_min: 0.005  # shallowest press; below it the band may miss the dough (paper: 5 mm)
tip_clearance: 0.005  # the fingertips stay this far above the table (0 = the paper's delta <= h)
