# Every number the paper reports, each beside the sentence it is read from: Matl & Bajcsy, "Learning
# Robotic Shaping of Elasto-Plastic Dough with an Elastic End-Effector" (LaTeX source: CITATION.cff).
# `dough identify` and `dough report` read their targets and the paper's column from here; no number
# of the paper is typed into code. Lengths as the paper gives them (inches, grams, N/mm).
palpation:
  sentence: >-
    the robot measured the stiffness of 50 grams of dough when hydrated with 1, 2, 3, 4, and 5 grams
    of water. The approximate stiffnesses were 1.23, 0.97, 0.85, 0.67, and 0.49 N/mm, respectively.
  dough_mass_g: 50
  doughs:                 # Table I (A, B, C) and the two doughs between them the text names
    C: {water_g: 1, stiffness_n_per_mm: 1.23}
    W2: {water_g: 2, stiffness_n_per_mm: 0.97}
    B: {water_g: 3, stiffness_n_per_mm: 0.85}
    W4: {water_g: 4, stiffness_n_per_mm: 0.67}
    A: {water_g: 5, stiffness_n_per_mm: 0.49}
  too_sticky_water_g: 6   # "Beyond 6 grams, the dough became too sticky to shape using the elastic membrane."
  indenter_diameter_mm: 30  # Fig. 5's caption: "for a 30mm diameter hemispherical rigid indenter"
exploration:
  sentence: >-
    The dataset for dough A consisted of four initializations, with 150 random actions sampled for
    each. For dough C, the training trajectories consisted of six initializations, with 100 random
    actions sampled for each. Random exploration was restarted with a new initialization once rate
    of progress (dough-lengthening) appeared to diminish substantially, which accounts for the
    difference in initializations between dough A and C.
  doughs:
    A: {initialisations: 4, rolls_per_init: 150}
    C: {initialisations: 6, rolls_per_init: 100}
  sparse_sentence: >-
    This was because the datapoints of dough C were very sparse in that goal range due to the nature
    of the stiffer dough and limited training time.
  slower_sentence: >-
    This difference was to compensate for the fact that dough C was stiffer and thus took longer to
    roll out than dough A.
workspace:
  sentence: The reachable workspace surface was approximately 1ft$\times$1ft.
  side_in: 12
experiments:
  fig2_planners:
    sentence: >-
      For each method, six independent rollouts were run for five different goal lengths of 2, 4, 6,
      8, and 10 inches, and the number of steps until the goal was reached was recorded.
    dough: A
    goals_in: [2, 4, 6, 8, 10]
    trials: 6
    horizon: 10           # "the planning horizon (H) and model iteration horizon (T) were both chosen to be 10 steps"
    refit_every: 10
    cem: {samples: 100, iterations: 3, smoothing: 0.5}  # "K=100, M=3, beta=0.5"
    on_policy_weight: 10  # "New data D_on were weighted 10x more than D_off"
  fig3a_fixed_vs_iterative:
    sentence: >-
      The goal states of dough A and C were set to 6in and 4in in length, respectively. [...] with
      H=5 as the planning horizon at each step and T=5 steps were taken before each model iteration.
      [...] For both fixed and iterative models, 15 rollouts were run per dough.
    goals_in: {A: 6, C: 4}
    trials: 15
    horizon: 5
    refit_every: 5
  fig3b_stiffness_init:
    sentence: >-
      For each initialization method, 10 rollouts for doughs A, B, and C were run, with goal states
      of 6, 5, and 4in, respectively.
    goals_in: {A: 6, B: 5, C: 4}
    trials: 10
claims:
  heuristic_vs_random:
    sentence: The heuristic method was on average $27.6\pm6.1\%$ more efficient than purely random sampling
    percent: 27.6
    plus_minus: 6.1
  cem_vs_heuristic:
    sentence: >-
      both RL methods were more efficient than the heuristic method ($33.4\pm18\%$ and
      $63.1\pm18.3\%$, respectively)
    percent: 33.4
    plus_minus: 18.0
  powell_vs_heuristic:
    sentence: >-
      both RL methods were more efficient than the heuristic method ($33.4\pm18\%$ and
      $63.1\pm18.3\%$, respectively)
    percent: 63.1
    plus_minus: 18.3
  powell_vs_cem:
    sentence: Numerical optimization was more efficient than RL with CEM across all goals
    every_goal: true
  iterative_vs_fixed:
    sentence: >-
      Using RL to iteratively refine the dynamics model reduced the number of steps to reach the goal
      by, on average, $45.8\%$.
    percent: 45.8
  stiffness_init:
    sentence: On average, initializing the model via stiffness estimations improved performance by $39.6\%$.
    percent: 39.6
fig4_trends:
  # Fig. 4 draws the actions of Fig. 3(a)'s rollouts: the fixed (red) and the iterative (yellow) model.
  # Each dough's sentence names a trend; `higher` and `modes` are its labels, judged by
  # dough_cli/experiments/trends.py against the state's action box (configs/actions.yaml): low and
  # high are below and above the box's middle, max is within delta_min of the box's upper end.
  experiment: fig3a_fixed_vs_iterative
  doughs:
    A:
      sentence: >-
        For dough A, while the fixed model has the robot repeatedly performing a shallow roll with low
        $\ell$, the iterative model pulls the action space towards higher values for $\ell$.
      higher: {action: ell, condition: iterative, than: fixed, than_level: low}
    C:
      sentence: >-
        For dough C, the iterative model applied either high $\ell$ and low $\delta$ actions or low $\ell$
        and maximum $\delta$ actions, resulting in high variance between the different rollouts.
      modes:
        condition: iterative
        of: [{ell: high, delta: low}, {ell: low, delta: max}]
# Not the paper's: how `dough report` judges our numbers against it (dough_cli/experiments/verdicts.py).
report:
  as_the_paper_share: 0.75  # a dough agrees where it keeps the paper's sign on this share of the data sets
