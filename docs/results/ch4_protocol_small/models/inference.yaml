# written by lbg_net.training.drive; paths are relative to this file
window: 5
rate_hz: 50.0
start_prior: occupancy
stiffness:
  models:
  - lambda_K.npz
  filter_window: 5
  modulation:
    s_min: -256.65211246394995
    s_max: 15.792532641385149
    k_min: 0.0
    k_max: 0.8
damping:
  models:
  - lambda_B.npz
  filter_window: 5
  modulation:
    s_min: -119.51238095055336
    s_max: 40.41935862823891
    k_min: 0.0
    k_max: 0.01
setpoints:
  steer: lambda_theta_steer.npz
  pedal: lambda_theta_pedal.npz
