# People, tracks and models of configs/studies/ch4_small.yaml: the ch4_small pipeline on
# two-cone tracks, so a 20-subject protocol runs in a few minutes.
study: ch4
subjects: 4
trials: 1
seed: 0
track_seed: 0
tracks: {cones: 2}
training:
  s_range: pretest        # issue 24: S_min by the pretest recipe (docs/chapter4.md)
  damping_max: rule       # zeta 0.7 on the wheel inertia at d_ref (docs/preregistration.md)
  stiffness_max: rule     # a full-lock error at d_ref asks the torque limit
  demonstrations: 3
  experts: 3
  calibration_runs: 2
  training_tracks: 3
  bic_states: [3, 6]
  n_mix: 1
  n_iter: 4
  setpoint_check_starts: 100   # as ch4_small: the training report, not the study (CI size)
guidance: {pedal_gain_scale: rule}   # eq. 36's g_p: a top-speed pedal error at v_max asks the pedal torque limit (docs/preregistration.md)
recognition: {enabled: false}
passivity: none            # the thesis's renderer (no tank)
