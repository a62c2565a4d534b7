# Beyond the paper: steps to 6 in (dough C: 4 in; its random rolls never passed 3.7 in) against the number of random rolls the model was trained
# on: the first 50, 100, 200, 400 rolls of the committed session (dough train --max-rows N ->
# DATA/models/<dough>-n<N>.json) and all 600 (<dough>.json), the paper's poly2 in the paper's loop
# (refit every T = 10 steps on those N rolls plus the episode's, weighted 10x).
# Run: dough compare learning_curve --executor process. Results: results/learning_curve/.
kind: compare
name: learning_curve
description: "Steps to the goal against the random rolls poly2 was trained on, Powell and CEM, doughs A and C, refitted in the loop"
seed: 17
trials: 4
roll:
  config: default
  overrides:
    horizon: 10
    refit_every: 10
    on_policy_weight: 10.0
    max_steps: 100
conditions:
  - {label: n50-Powell, dough: A, model_init: A-n50, planner: {kind: powell}, goals_in: [6]}
  - {label: n50-CEM, dough: A, model_init: A-n50, planner: {kind: cem}, goals_in: [6]}
  - {label: n100-Powell, dough: A, model_init: A-n100, planner: {kind: powell}, goals_in: [6]}
  - {label: n100-CEM, dough: A, model_init: A-n100, planner: {kind: cem}, goals_in: [6]}
  - {label: n200-Powell, dough: A, model_init: A-n200, planner: {kind: powell}, goals_in: [6]}
  - {label: n200-CEM, dough: A, model_init: A-n200, planner: {kind: cem}, goals_in: [6]}
  - {label: n400-Powell, dough: A, model_init: A-n400, planner: {kind: powell}, goals_in: [6]}
  - {label: n400-CEM, dough: A, model_init: A-n400, planner: {kind: cem}, goals_in: [6]}
  - {label: n600-Powell, dough: A, model_init: A, planner: {kind: powell}, goals_in: [6]}
  - {label: n600-CEM, dough: A, model_init: A, planner: {kind: cem}, goals_in: [6]}
  - {label: n50-Powell, dough: C, model_init: C-n50, planner: {kind: powell}, goals_in: [4]}
  - {label: n50-CEM, dough: C, model_init: C-n50, planner: {kind: cem}, goals_in: [4]}
  - {label: n100-Powell, dough: C, model_init: C-n100, planner: {kind: powell}, goals_in: [4]}
  - {label: n100-CEM, dough: C, model_init: C-n100, planner: {kind: cem}, goals_in: [4]}
  - {label: n200-Powell, dough: C, model_init: C-n200, planner: {kind: powell}, goals_in: [4]}
  - {label: n200-CEM, dough: C, model_init: C-n200, planner: {kind: cem}, goals_in: [4]}
  - {label: n400-Powell, dough: C, model_init: C-n400, planner: {kind: powell}, goals_in: [4]}
  - {label: n400-CEM, dough: C, model_init: C-n400, planner: {kind: cem}, goals_in: [4]}
  - {label: n600-Powell, dough: C, model_init: C, planner: {kind: powell}, goals_in: [4]}
  - {label: n600-CEM, dough: C, model_init: C, planner: {kind: cem}, goals_in: [4]}
