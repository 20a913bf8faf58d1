# Chapter 2 (simulated): both experiments with the same 18 subjects and the same models.
#   experiment 1 (Table 1): the 10 cm square {down, right, up, left}, TC Low;
#   experiment 2 (Table 2): the peg-transfer route, TC Medium;
#   Tables 3-4: two-way repeated-measures ANOVA HG mode x TC, simple effects + Tukey.
#   lbg-net experiment configs/experiments/ch2.yaml --out results/ch2
# The gesture models are trained in the run on basic-gesture strokes (never on the
# square or the peg route) and cached in <out>/models; set models_dir to reuse a
# `lbg-net demonstrate ch2` folder. Eq. 10's GS_min from the pretest recipe by default
# (issue 24; docs/preregistration.md).
study: ch2
subjects: 18
trials: 1
seed: 0
tasks: [square, peg]
peg_route: default
square_side_m: 0.10
modes: [NHG, CS-HG, HMM-HG, HCRF-HG]
skill_low: 0.0          # 0 = novice preset, 1 = expert preset (uniform draw per subject)
skill_high: 0.4
next_gesture: on_arrival   # or on_schedule: the next gesture starts on time, wherever the tool is
arrival_tolerance_m: 0.005
arm_stiffness_scale: 1.0   # every subject's arm stiffness K_a times this
constant_stiffness: 118.0  # CS-HG
training:
  users: 9              # thesis: nine users, each basic gesture ten times
  repetitions: 10
  n_states: 15          # thesis: 15 states, 2 mixtures per gesture HMM (right, up, left, down)
  n_mix: 2
  n_iter: 20
  hcrf_hidden: 15       # thesis: one HCRF, 15 hidden states, 6 gestures
  hcrf_max_iter: 100
  window: 5             # 0.1 s at 50 Hz
  filter_window: 3      # 3-point moving average of K
  k_max: 222.0          # eq. 10: K in [0, 222] N/m
  # issue 24: the thesis's pretest recipe (GS_min = the threshold minimising the pretest
  # cohort's balanced window recognition error, GS_max as printed); printed constants:
  # calibration: thesis; also mean_gain | percentile (lbg_net/training/stylus.py)
  calibration: pretest
  hcrf_range: posterior # HCRF GS in [-ln 6, 0] (eq. 8's whole domain); or thesis ([-400, 0] as printed)
  feature_units: mm     # as the Phantom reports (OpenHaptics: mm); or SI
passivity: none         # the thesis's renderer (no energy tank); tank: docs/passivity.md
negative_control: true     # HMM-HG with the gain range [0, 0] on NHG's noise: must equal NHG (negative_control.txt)
tank_arm: true             # the stylus tank as its own arm: every guided mode again with it (tank_arm.txt)
tank: device               # the arm's tank from the device: peak force over the stroke at which K_max asks it (F^2/K_max), strict
