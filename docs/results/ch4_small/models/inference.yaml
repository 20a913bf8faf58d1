# written by lbg_net.training.drive; paths are relative to this file
window: 5
rate_hz: 50.0
start_prior: occupancy
stiffness:
  models:
  - lambda_K.npz
  filter_window: 5
  modulation:
    s_min: -1255.6079473069285
    s_max: 62.88115828611041
    k_min: 0.0
    k_max: 0.8
damping:
  models:
  - lambda_B.npz
  filter_window: 5
  modulation:
    s_min: -419.22727934767283
    s_max: 89.30824048269514
    k_min: 0.0
    k_max: 0.01
setpoints:
  steer: lambda_theta_steer.npz
  pedal: lambda_theta_pedal.npz
