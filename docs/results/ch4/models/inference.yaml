# written by lbg_net.training.drive; paths are relative to this file
window: 5
rate_hz: 50.0
start_prior: occupancy
stiffness:
  models:
  - lambda_K.npz
  filter_window: 5
  modulation:
    s_min: -11154.251949586229
    s_max: 52.882827646722504
    k_min: 0.0
    k_max: 0.8
damping:
  models:
  - lambda_B.npz
  filter_window: 5
  modulation:
    s_min: -7350.506494798122
    s_max: 83.7225011384505
    k_min: 0.0
    k_max: 0.01
setpoints:
  steer: lambda_theta_steer.npz
  pedal: lambda_theta_pedal.npz
