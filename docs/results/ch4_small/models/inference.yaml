# written by lbg_net.training.drive; paths are relative to this file
window: 5
rate_hz: 50.0
start_prior: occupancy
stiffness:
  models:
  - lambda_K.npz
  filter_window: 5
  modulation:
    s_min: -70.5738068103892
    s_max: -0.9835224012760015
    k_min: 0.0
    k_max: 0.24
damping:
  models:
  - lambda_B.npz
  filter_window: 5
  modulation:
    s_min: -13.851792432832426
    s_max: 30.303047472757434
    k_min: 0.0
    k_max: 0.058196907134314274
setpoints:
  steer: lambda_theta_steer.npz
  pedal: lambda_theta_pedal.npz
