# One HCRF for all six gestures (chapter 2: 15 hidden states), trained on 5-sample windows
# as used for the streaming similarity of eq. 8.
model: hcrf
features: [x, y, z, vx, vy, vz, ax, ay, az]
units: [m, m, m, m/s, m/s, m/s, m/s^2, m/s^2, m/s^2]
data: [gestures_train.csv]
output: gestures_hcrf.npz
hcrf:
  n_hidden: 15
  sigma2: 10.0
  max_iter: 300
  random_state: 0
  window: 5
  window_step: 5
