# Beyond the paper: every model of the zoo in the MPC loop, with the paper's planners.
# Each model is trained on the dough's own data (own) or the other dough's (other: dough A planned with
# C's model and back), kept fixed (refit: false: a refit would fit the paper's poly2, see
# dough_cli/models), to 6 in (dough C: 4 in; its random rolls never passed 3.7 in). Models: DATA/models/<dough>[-<kind>].json from `make models`.
# Run: dough compare models --executor process. Results: results/models/.
kind: compare
name: models
description: "Steps to the goal for each dynamics model (poly2, poly3, GP, MLP, bootstrap ensemble), own and other dough's data, Powell and CEM, fixed model"
seed: 16
trials: 3
roll:
  config: default
  overrides:
    horizon: 10
    refit_every: 10
    on_policy_weight: 10.0
    max_steps: 100
conditions:
  - {label: poly2-own-Powell, dough: A, model_init: A, planner: {kind: powell}, refit: false, goals_in: [6]}
  - {label: poly2-own-CEM, dough: A, model_init: A, planner: {kind: cem}, refit: false, goals_in: [6]}
  - {label: poly2-other-Powell, dough: A, model_init: C, planner: {kind: powell}, refit: false, goals_in: [6]}
  - {label: poly2-other-CEM, dough: A, model_init: C, planner: {kind: cem}, refit: false, goals_in: [6]}
  - {label: poly3-own-Powell, dough: A, model_init: A-poly3, planner: {kind: powell}, refit: false, goals_in: [6]}
  - {label: poly3-own-CEM, dough: A, model_init: A-poly3, planner: {kind: cem}, refit: false, goals_in: [6]}
  - {label: poly3-other-Powell, dough: A, model_init: C-poly3, planner: {kind: powell}, refit: false, goals_in: [6]}
  - {label: poly3-other-CEM, dough: A, model_init: C-poly3, planner: {kind: cem}, refit: false, goals_in: [6]}
  - {label: gp-own-Powell, dough: A, model_init: A-gp, planner: {kind: powell}, refit: false, goals_in: [6]}
  - {label: gp-own-CEM, dough: A, model_init: A-gp, planner: {kind: cem}, refit: false, goals_in: [6]}
  - {label: gp-other-Powell, dough: A, model_init: C-gp, planner: {kind: powell}, refit: false, goals_in: [6]}
  - {label: gp-other-CEM, dough: A, model_init: C-gp, planner: {kind: cem}, refit: false, goals_in: [6]}
  - {label: mlp-own-Powell, dough: A, model_init: A-mlp, planner: {kind: powell}, refit: false, goals_in: [6]}
  - {label: mlp-own-CEM, dough: A, model_init: A-mlp, planner: {kind: cem}, refit: false, goals_in: [6]}
  - {label: mlp-other-Powell, dough: A, model_init: C-mlp, planner: {kind: powell}, refit: false, goals_in: [6]}
  - {label: mlp-other-CEM, dough: A, model_init: C-mlp, planner: {kind: cem}, refit: false, goals_in: [6]}
  - {label: ensemble-own-Powell, dough: A, model_init: A-ensemble, planner: {kind: powell}, refit: false, goals_in: [6]}
  - {label: ensemble-own-CEM, dough: A, model_init: A-ensemble, planner: {kind: cem}, refit: false, goals_in: [6]}
  - {label: ensemble-other-Powell, dough: A, model_init: C-ensemble, planner: {kind: powell}, refit: false, goals_in: [6]}
  - {label: ensemble-other-CEM, dough: A, model_init: C-ensemble, planner: {kind: cem}, refit: false, goals_in: [6]}
  - {label: poly2-own-Powell, dough: C, model_init: C, planner: {kind: powell}, refit: false, goals_in: [4]}
  - {label: poly2-own-CEM, dough: C, model_init: C, planner: {kind: cem}, refit: false, goals_in: [4]}
  - {label: poly2-other-Powell, dough: C, model_init: A, planner: {kind: powell}, refit: false, goals_in: [4]}
  - {label: poly2-other-CEM, dough: C, model_init: A, planner: {kind: cem}, refit: false, goals_in: [4]}
  - {label: poly3-own-Powell, dough: C, model_init: C-poly3, planner: {kind: powell}, refit: false, goals_in: [4]}
  - {label: poly3-own-CEM, dough: C, model_init: C-poly3, planner: {kind: cem}, refit: false, goals_in: [4]}
  - {label: poly3-other-Powell, dough: C, model_init: A-poly3, planner: {kind: powell}, refit: false, goals_in: [4]}
  - {label: poly3-other-CEM, dough: C, model_init: A-poly3, planner: {kind: cem}, refit: false, goals_in: [4]}
  - {label: gp-own-Powell, dough: C, model_init: C-gp, planner: {kind: powell}, refit: false, goals_in: [4]}
  - {label: gp-own-CEM, dough: C, model_init: C-gp, planner: {kind: cem}, refit: false, goals_in: [4]}
  - {label: gp-other-Powell, dough: C, model_init: A-gp, planner: {kind: powell}, refit: false, goals_in: [4]}
  - {label: gp-other-CEM, dough: C, model_init: A-gp, planner: {kind: cem}, refit: false, goals_in: [4]}
  - {label: mlp-own-Powell, dough: C, model_init: C-mlp, planner: {kind: powell}, refit: false, goals_in: [4]}
  - {label: mlp-own-CEM, dough: C, model_init: C-mlp, planner: {kind: cem}, refit: false, goals_in: [4]}
  - {label: mlp-other-Powell, dough: C, model_init: A-mlp, planner: {kind: powell}, refit: false, goals_in: [4]}
  - {label: mlp-other-CEM, dough: C, model_init: A-mlp, planner: {kind: cem}, refit: false, goals_in: [4]}
  - {label: ensemble-own-Powell, dough: C, model_init: C-ensemble, planner: {kind: powell}, refit: false, goals_in: [4]}
  - {label: ensemble-own-CEM, dough: C, model_init: C-ensemble, planner: {kind: cem}, refit: false, goals_in: [4]}
  - {label: ensemble-other-Powell, dough: C, model_init: A-ensemble, planner: {kind: powell}, refit: false, goals_in: [4]}
  - {label: ensemble-other-CEM, dough: C, model_init: A-ensemble, planner: {kind: cem}, refit: false, goals_in: [4]}
