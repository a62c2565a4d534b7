# dough identify: the simulator's least-known parameters fitted to the paper's planner-free
# observations (dough_cli/identify/targets.py; docs/identification.md). A study moves only its `free`
# parameters; every other value stays as configs/doughs/*.yaml and configs/sim.yaml have it.
# Epsilon, the step cap and the goals belong to the experiments: identification changes none of them.
seed: 0                     # the sampler's seed (Optuna's TPE); --workers 1 reproduces a study exactly
palpation:                  # Table I: 20 palpations a dough (at 5 the standard error alone is 7-16 %)
  repeats: 20
  fit_seed: 100             # the balls a study palpates ...
  check_seed: 200           # ... and disjoint ones that --check and the report judge it on
  tolerance: 0.05           # the mean within 5 % of the paper's value
exploration:                # the paper's protocol (configs/collect/A.yaml, C.yaml), frames off
  reach_in: {A: 8, C: 4}    # C "sparse" in the 4-6 in range; A past 8 in, so Fig. 2's goals lie in its data
  tail_share: 0.2           # a ball's first and last fifth of rolls, compared
trials:                     # random sampling and the heuristic reach every Fig. 2 goal on dough A ...
  experiment: fig2_planners
  conditions: [random, heuristic]
  dough: A
  seed: 1002                # ... on trial seeds of their own (fig2_planners draws from seed 2): held out
  trials: 6
  min_reached: 5
studies:
  A:                        # dough A's material (its water sets it apart), with the band as it is
    doughs: [A]
    free: &material
      material.yield_strain: {low: 0.01, high: 0.10, log: true, why: "springback share; Play-Doh's is unmeasured"}
      material.static_fraction: {low: 0.1, high: 0.9, why: "rate-independent share of the flow stress"}
      material.flow_index: {low: 0.1, high: 0.6, why: "Herschel-Bulkley index of pastes and doughs"}
      material.table_friction_factor: {low: 0.2, high: 1.0, why: "how much of the shear strength sticks to the table"}
      material.palpation_factor: {low: 0.3, high: 1.0, why: "what palpation reads of the modulus Table I sets"}
  C:
    doughs: [C]
    free: *material
  band:                     # the band and its friction, shared by every dough
    doughs: [A, C]
    free:
      band.stiffness_n_per_m: {low: 150.0, high: 450.0, log: true, why: "two sewn elastic bands, unmeasured"}
      band.friction: {low: 0.4, high: 2.0, why: "rubber on dough"}
between:                    # B, W2 and W4 have no study: their material is linear in water between C (1 g)
  doughs: [W2, B, W4]       # and A (5 g), written with A's or C's --write-configs; their Table I is a prediction
  ends: [C, A]
  fields: [yield_strain, static_fraction, flow_index, table_friction_factor, palpation_factor]
