# Random exploration for dough A (paper Sec. V-D): 4 initialisations x 150 random rolls = 600 transitions.
# Override any field with --set, e.g. --set protocol.rolls_per_init=5 --set frames.every=0.
dough: A                  # configs/doughs/A.yaml (a name, or a path ending in .yaml)
bounds: actions           # configs/actions.yaml
workspace: workspace      # configs/workspace.yaml
backend:
  kind: sim               # sim | replay | hardware
seed: 0                   # the one seed: initialisations get children of it (numpy SeedSequence)
protocol:
  initialisations: 4      # fresh balls (paper Sec. V-D); one that ends early is not made up for
  rolls_per_init: 150     # random rolls from each ball, unless it ends early where it physically must
  restart:
    max_length: 0.3048    # end a ball once the log is longer than the workspace (m, 12 in)
    progress: null        # or {window: 10, min_share: 0.1}: end it once the last 10 rolls gained less than
                          # a tenth of its first 10 (the paper's "once rate of progress ... diminish")
frames:
  every: 1                # keep every frame (0: none, n: every n-th)
  crop: true              # cut each frame to the pixels perception found the dough in ...
  margin_px: 24           # ... plus this many pixels of table on every side
