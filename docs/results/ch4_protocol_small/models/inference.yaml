# written by lbg_net.training.drive; paths are relative to this file
window: 5
rate_hz: 50.0
start_prior: occupancy
stiffness:
  models:
  - lambda_K.npz
  filter_window: 5
  modulation:
    s_min: -29.747473818168512
    s_max: 7.8509524135371365
    k_min: 0.0
    k_max: 0.24
damping:
  models:
  - lambda_B.npz
  filter_window: 5
  modulation:
    s_min: 29.67912814375552
    s_max: 39.70307793740925
    k_min: 0.0
    k_max: 0.058196907134314274
setpoints:
  steer: lambda_theta_steer.npz
  pedal: lambda_theta_pedal.npz
