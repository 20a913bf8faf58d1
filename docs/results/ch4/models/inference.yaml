# written by lbg_net.training.drive; paths are relative to this file
window: 5
rate_hz: 50.0
start_prior: occupancy
stiffness:
  models:
  - lambda_K.npz
  filter_window: 5
  modulation:
    s_min: -82.54478382117959
    s_max: 0.6700290364723358
    k_min: 0.0
    k_max: 0.24
damping:
  models:
  - lambda_B.npz
  filter_window: 5
  modulation:
    s_min: -21.56320416570893
    s_max: 28.23075622729378
    k_min: 0.0
    k_max: 0.058196907134314274
setpoints:
  steer: lambda_theta_steer.npz
  pedal: lambda_theta_pedal.npz
