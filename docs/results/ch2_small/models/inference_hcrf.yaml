# written by lbg_net.training.stylus (hcrf, calibration pretest); paths are relative to this file
window: 5
rate_hz: 50.0
start_prior: occupancy
stiffness:
  models:
  - gestures_hcrf.npz
  filter_window: 3
  modulation:
    s_min: -0.00558625943280644
    s_max: 0.0
    k_min: 0.0
    k_max: 222.0
