# Small chapter 2 study for CI: 3 subjects on a 5 cm square, tiny models.
#   lbg-net experiment configs/experiments/ch2_small.yaml --out /tmp/ch2_small
study: ch2
subjects: 3
trials: 1
seed: 0
task: square
square_side_m: 0.05
modes: [NHG, CS-HG, HMM-HG, HCRF-HG]
skill_low: 0.0
skill_high: 0.3
pace_error_m: 0.005
training:
  demonstrations: 2
  peg_routes: 0
  square_side_m: 0.05
  heldout: 1
  calibration_runs: 1
  n_states: 4
  n_mix: 1
  n_iter: 5
  hcrf_hidden: 4
  hcrf_max_iter: 25
