# The embedded simulator (dough_cli.config.backend.SimBackendConfig), its defaults: every field is
# written out in configs/sim.yaml and explained in docs/simulator.md.
#   dough roll --goal 6in --backend configs/backends/sim.yaml     (the same as no --backend)
kind: sim
