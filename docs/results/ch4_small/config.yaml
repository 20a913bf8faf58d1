# CI-sized chapter 4 study: the same pipeline as ch4.yaml (random tracks, thesis
# set-points, BIC, recognition, negative control), few people and small models.
# lbg-net experiment configs/experiments/ch4_small.yaml --out docs/results/ch4_small
study: ch4
subjects: 3               # 4 until issue 22 (CI time: no test over 60 s); docs/chapter4.md
trials: 1
seed: 0
track_seed: 0
training:
  s_range: pretest        # issue 24: S_min by the pretest recipe (docs/chapter4.md)
  damping_max: rule       # zeta 0.7 on the wheel inertia at d_ref (docs/preregistration.md)
  stiffness_max: rule     # a full-lock error at d_ref asks the torque limit
  demonstrations: 3
  experts: 3
  calibration_runs: 2
  training_tracks: 3
  bic_states: [3, 6, 9]
  n_mix: 1
  setpoint_check_starts: 100
guidance: {pedal_gain_scale: rule}   # eq. 36's g_p: a top-speed pedal error at v_max asks the pedal torque limit (docs/preregistration.md)
negative_control: true
recognition: {enabled: true, n_iter: 4}
passivity: none            # the thesis's renderer (no tank)
tank_arm: true             # the tank measured as its own arm (tank_arm.txt)
tank: device               # the arm's tanks sized from the devices alone (rule.tank.max_j, rule.pedal_tank.max_j), strict
