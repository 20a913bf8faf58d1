# Chapter 4: λ_θs — Bakis HMM over steering angle and rate, states by BIC, used by HMM-GMR
# for the reference θ̂_s and θ̂̇_s (eq. 20-22).
model: hmm_gmr
features: [theta_s, theta_s_dot]
units: [rad, rad/s]
data: [steering_demos.csv]
output: steering_gmr.npz
hmm:
  n_states: {bic: [10, 25]}
  topology: bakis
  max_jump: 1
  n_iter: 100
  min_covar: 1.0e-3      # covariance floor: this fraction of each feature's training variance (covar_floor: absolute for units²)
  random_state: 0
gmr:
  theta: [theta_s]
  theta_dot: [theta_s_dot]
  weights: joint
