# Chapter 3 study (thesis 3.5, Tables 5 and 6), simulated: 5 experts without guidance,
# 7 residents with learning-based guidance, 7 residents without; 3 trials each, on the
# core-decompression path (every bone layer) through the 0.5 mm femur phantom.
study: ch3
experts: 5
residents_lbg: 7
residents_ng: 7
trials: 3
seed: 0
path: core
spacing_m: 0.0005
cortical_thickness_m: 0.003
noise_std: 20.0
max_time_s: 120.0
expert_hidden: 9
resident_hidden: 12
sigma2: 10.0
max_iter: 100
window: 5                  # n of eq. 15 (0.1 s at 50 Hz)
similarity: label          # label: log P(layer under the tip | O_n); max: eq. 15 literally
ms_min: null               # null: calibrated on the resident (pretest) windows; -2500 = thesis range
ms_calibration_percentile: 5.0
ms_max: 0.0
k_min: 0.0
k_max: 250.0
smoothing: 3               # moving average of the gain
cross_validation: subject  # leave-one-subject-out (trial: leave-one-trial-out, 3x the fits)
