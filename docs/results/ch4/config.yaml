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
  s_range: pretest        # issue 24: S_min by the pretest recipe (docs/chapter4.md)
  damping_max: rule       # zeta 0.7 on the wheel inertia at d_ref (docs/preregistration.md)
  stiffness_max: rule     # a full-lock error at d_ref asks the torque limit
  demonstrations: 8
  experts: 4
  calibration_runs: 4
  n_mix: 2
guidance: {pedal_gain_scale: rule}   # eq. 36's g_p: a top-speed pedal error at v_max asks the pedal torque limit (docs/preregistration.md)
negative_control: true
recognition: {enabled: true}
passivity: none            # the thesis's renderer (no tank)
tank_arm: true             # the tank measured as its own arm (tank_arm.txt)
tank: device               # the arm's tanks sized from the devices alone (rule.tank.max_j, rule.pedal_tank.max_j), strict
