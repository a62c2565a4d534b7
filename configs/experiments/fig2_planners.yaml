# Paper Sec. VI-A, Fig. 2: four ways of choosing actions on dough A with the model of dough A.
# 6 trials per goal; H = T = 10; CEM with K = 100, M = 3, beta = 0.5; on-policy rows weighted 10x.
# Run: dough compare fig2_planners [--executor process]. Results: results/fig2_planners/.
kind: compare
name: fig2_planners
description: "Steps to the goal on dough A (model f_A) for each action-selection method (paper Fig. 2)"
seed: 2
trials: 6
roll:
  config: default             # configs/roll/default.yaml, with these fields replaced:
  overrides:
    horizon: 10               # H (paper)
    refit_every: 10           # T (paper)
    on_policy_weight: 10.0    # D_on weighted 10x D_off (paper)
    max_steps: 100            # not in the paper: a failed trial ends here and counts as 100 steps
conditions:
  - label: random             # paper Sec. IV-C: uniform samples from the state's action box
    dough: A
    model_init: none
    planner: {kind: random}
    refit: false              # it plans without a model: refitting one would change nothing
    goals_in: [2, 4, 6, 8, 10]
  - label: heuristic          # paper Sec. IV-D: ell = 4/5 ell_max, delta = h - h_goal / 2
    dough: A
    model_init: none
    planner: {kind: heuristic}
    refit: false
    goals_in: [2, 4, 6, 8, 10]
  - label: CEM                # paper Sec. IV-F-1: random shooting refined by the cross-entropy method
    dough: A
    model_init: A
    planner: {kind: cem, n_samples: 100, n_iterations: 3, smoothing: 0.5}
    goals_in: [2, 4, 6, 8, 10]
  - label: Powell             # paper Sec. IV-F-2: numerical optimisation of the H-step sequence
    dough: A
    model_init: A
    planner: {kind: powell}
    goals_in: [2, 4, 6, 8, 10]
figure:
  progression_goal_in: 6      # the right panel: l per step of trial 0 at 6 in for every method
  colors: {random: tab:gray, heuristic: tab:green, CEM: tab:orange, Powell: tab:blue}
