# Chapter 4 simulated study (thesis Table 7): NG vs SG-VIC vs MG-VIC.
# 20 simulated novices x 2 random slalom tracks x 3 modes; models trained in the
# thesis form (lambda_K, lambda_B, HMM-GMR lambda_theta_s / lambda_theta_p on
# (theta, theta_dot)), states by the effective BIC (training defaults:
# start grid 2..12, extended while the minimum is on an edge), on training tracks other than the test tracks.
# lbg-net experiment configs/experiments/ch4.yaml --out results/ch4
study: ch4
subjects: 20
trials: 2
seed: 0
track_seed: 0                 # test tracks 0..39; training tracks from training.track_seed (10000)
tracks: {cones: 4}
training:
  demonstrations: 8
  experts: 4
  calibration_runs: 4
  n_mix: 2
guidance: {pedal_gain_scale: 10.0}
negative_control: true
recognition: {enabled: true}
