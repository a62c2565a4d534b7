# Paper Fig. 4: the actions chosen against percent of steps to the goal, for doughs A and C.
# Every trial is drawn, reached (solid) and not reached (dashed) apart: a method that never reaches
# the goal on a dough still has its lines.
# Runs nothing: it reads steps.csv of fig3a_fixed_vs_iterative and fig3b_stiffness_init (run those first).
# Colours as in the paper: red fixed wrong model, yellow iterative from the wrong model, blue stiffness init.
kind: actions
name: fig4_actions
description: "Actions over the course of the rollout (paper Fig. 4)"
doughs: [A, C]
bins: 10                      # bins of 10 % of each trial's steps
series:
  - {source: fig3a_fixed_vs_iterative, condition: fixed, label: "fixed, wrong model", color: tab:red}
  - {source: fig3a_fixed_vs_iterative, condition: iterative, label: "iterative, wrong init", color: gold}
  - {source: fig3b_stiffness_init, condition: stiffness, label: "stiffness init", color: tab:blue}
