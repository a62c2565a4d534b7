# The learn-and-act check: steps and success to 6 in for each planner on doughs A and C (own model).
# Not a figure of the paper. Run: dough compare planners_6in --executor process
kind: compare
name: planners_6in
description: "Every planner to the goal on doughs A and C with their own model (the learn-and-act check)"
seed: 7
trials: 3
roll:
  config: default
  overrides:
    horizon: 10
    refit_every: 10
    max_steps: 100
conditions:
  - {label: random, dough: A, model_init: none, planner: {kind: random}, refit: false, goals_in: [6]}
  - {label: heuristic, dough: A, model_init: none, planner: {kind: heuristic}, refit: false, goals_in: [6]}
  - {label: CEM, dough: A, model_init: A, planner: {kind: cem}, goals_in: [6]}
  - {label: Powell, dough: A, model_init: A, planner: {kind: powell}, goals_in: [6]}
  - {label: random, dough: C, model_init: none, planner: {kind: random}, refit: false, goals_in: [6]}
  - {label: heuristic, dough: C, model_init: none, planner: {kind: heuristic}, refit: false, goals_in: [6]}
  - {label: CEM, dough: C, model_init: C, planner: {kind: cem}, goals_in: [6]}
  - {label: Powell, dough: C, model_init: C, planner: {kind: powell}, goals_in: [6]}
