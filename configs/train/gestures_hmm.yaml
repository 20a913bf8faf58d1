# One Bakis HMM per gesture (chapter 2: right/up/left/down/in/out; features x, ẋ, ẍ at 50 Hz).
# Paths are relative to this file. Make example data with:
#   python -m lbg_net.models.synthetic gestures --out gestures_train.csv --per-class 20 --seed 0
model: hmm_classifier
features: [x, y, z, vx, vy, vz, ax, ay, az]
units: [m, m, m, m/s, m/s, m/s, m/s^2, m/s^2, m/s^2]
data: [gestures_train.csv]
output: gestures_hmm.npz
hmm:
  n_states: 3            # or  n_states: {bic: [2, 8]}
  n_mix: 1
  topology: bakis
  max_jump: 1
  n_iter: 50
  tol: 0.01
  min_covar: 1.0e-3      # covariance floor: this fraction of each feature's training variance
  random_state: 0
