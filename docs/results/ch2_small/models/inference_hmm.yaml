# written by lbg_net.training.stylus (hmm, calibration pretest); paths are relative to this file
window: 5
rate_hz: 50.0
start_prior: occupancy
stiffness:
  models:
  - hmm_down.npz
  - hmm_left.npz
  - hmm_right.npz
  - hmm_up.npz
  filter_window: 3
  modulation:
    s_min: 26.186988649756117
    s_max: 310.8489875541961
    k_min: 0.0
    k_max: 222.0
