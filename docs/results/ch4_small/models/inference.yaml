# written by lbg_net.training.drive; paths are relative to this file
window: 5
rate_hz: 50.0
start_prior: occupancy
stiffness:
  models:
  - lambda_K.npz
  filter_window: 5
  modulation:
    s_min: -154.55119395706407
    s_max: 6.353280630472362
    k_min: 0.0
    k_max: 0.8
damping:
  models:
  - lambda_B.npz
  filter_window: 5
  modulation:
    s_min: -130.33885362066354
    s_max: 42.103638944288534
    k_min: 0.0
    k_max: 0.01
setpoints:
  steer: lambda_theta_steer.npz
  pedal: lambda_theta_pedal.npz
