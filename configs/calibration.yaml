# dough calibrate-stiffness (paper Sec. IV-G, Fig. 5, Table I). Lengths in metres.
force:                    # --force-model: press the band onto a rigid hemisphere on the force sensor
  ells: [0.04, 0.05, 0.06, 0.07, 0.08]                 # band lengths (stretch states)
  deltas: [0.0025, 0.005, 0.0075, 0.01, 0.015, 0.02, 0.025, 0.03, 0.035, 0.04]   # indentation depths
  repeats: 2              # presses per grid point (the indenter itself is the backend's: the
                          # simulator's backend.indenter_radius, the paper's 30 mm hemisphere)
palpation:                # --dough NAME: press until the camera sees the top deflect
  ell: 0.06               # band length while palpating
  step: 0.0005            # press 0.5 mm deeper each time
  max_depth: 0.02         # give up past 20 mm
  threshold: 0.001        # a 1 mm deflection of the perceived top counts as "seen"
  repeats: 5              # fresh balls palpated; report their mean and spread
  seed: 0
backend:
  kind: sim
bounds: actions           # configs/actions.yaml
workspace: workspace      # configs/workspace.yaml
