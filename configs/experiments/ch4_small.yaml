# CI-sized chapter 4 study: few subjects, small models.
study: ch4
world: ../worlds/slalom_tight.yaml
subjects: 3
seed: 0
training: {demonstrations: 2, calibration_runs: 1, n_states: 8, n_mix: 1, n_iter: 4}
guidance: {pedal_gain_scale: 10.0}
