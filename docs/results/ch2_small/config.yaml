# Small chapter 2 study for CI: 2 subjects, both tasks (5 cm square, the peg route),
# tiny models trained in the run on basic-gesture strokes.
#   lbg-net experiment configs/experiments/ch2_small.yaml --out docs/results/ch2_small
study: ch2
subjects: 2             # 3 until issue 22 (CI time: no test over 60 s); docs/chapter2.md
trials: 1
seed: 0
tasks: [square, peg]
square_side_m: 0.05
modes: [NHG, CS-HG, HMM-HG, HCRF-HG]
skill_low: 0.0
skill_high: 0.3
training:
  calibration: pretest   # the thesis's pretest recipe (issue 24)
  feature_units: mm
  users: 2
  repetitions: 3
  heldout_users: 1
  pretest_novices: 1
  n_states: 4
  n_mix: 1
  n_iter: 5
  hcrf_hidden: 4
  hcrf_max_iter: 25
passivity: none         # the thesis's renderer
negative_control: true     # HMM-HG with the gain range [0, 0] on NHG's noise: must equal NHG (negative_control.txt)
# tank_arm: the full ch2.yaml drives it; tests/stylus/test_ch2_study.py on a tiny config (CI time)
