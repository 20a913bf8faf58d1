# written by lbg_net.training.drive; paths are relative to this file
window: 5
rate_hz: 50.0
start_prior: occupancy
stiffness:
  models:
  - lambda_K.npz
  filter_window: 5
  modulation:
    s_min: -2213.7843233857784
    s_max: 62.46556849167561
    k_min: 0.0
    k_max: 0.8
damping:
  models:
  - lambda_B.npz
  filter_window: 5
  modulation:
    s_min: -2753.00532547162
    s_max: 92.46061597537542
    k_min: 0.0
    k_max: 0.01
setpoints:
  steer: lambda_theta_steer.npz
  pedal: lambda_theta_pedal.npz
