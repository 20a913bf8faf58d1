# Chapter 2, experiment 2 (simulated): 18 subjects, peg-transfer task, four modes
# NHG / CS-HG / HMM-HG / HCRF-HG; repeated-measures ANOVA + Bonferroni (Table 2).
# Experiment 1 (Table 1): task: square, modes: [NHG, CS-HG, HMM-HG].
#   lbg-net experiment configs/experiments/ch2.yaml --out results/ch2
# The gesture models are trained in the run (expert demonstrations, guidance off)
# and cached in <out>/models; set models_dir to reuse a `lbg-net demonstrate ch2` folder.
study: ch2
subjects: 18
trials: 1
seed: 0
task: peg
peg_route: default
modes: [NHG, CS-HG, HMM-HG, HCRF-HG]
skill_low: 0.0          # 0 = novice preset, 1 = expert preset (uniform draw per subject)
skill_high: 0.4
pace_error_m: 0.005     # operator slows down when off the path (see lbg_net/trials/stylus.py)
constant_stiffness: 118.0
training:
  demonstrations: 6
  peg_routes: 2
  heldout: 2
  calibration_runs: 2
  n_states: 15          # thesis: 15 states, 2 mixtures per gesture HMM
  n_mix: 2
  n_iter: 20
  hcrf_hidden: 15       # thesis: one HCRF, 15 hidden states, 6 gestures
  hcrf_max_iter: 100
  window: 5             # 0.1 s at 50 Hz
  filter_window: 3      # 3-point moving average of K
  k_max: 222.0          # eq. 10: K in [0, 222] N/m
  calibration: mean_gain   # or: percentile | thesis (GS in [-400, 0]); see lbg_net/training/stylus.py
  target_gain: 118.0
