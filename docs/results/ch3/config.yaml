# Chapter 3 study (thesis 3.5, Tables 5 and 6), simulated: 5 experts without guidance,
# 7 residents with learning-based guidance, 7 residents without; 3 trials each, on the
# core-decompression path (every bone layer) through the 0.5 mm femur phantom.
# The thesis's method is the default; docs/chapter3.md lists every option and its measured effect.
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
similarity: max            # eq. 15: max_y log P(y | O_n); true_layer: log P(layer under the tip | O_n) (ablation)
ms_range: pretest          # issue 24: ms_min = the threshold minimising the pretest cohort's balanced
                           # window recognition error (its own people, pretest_seed), ms_max below;
                           # thesis: the printed ms_min..ms_max; calibrated: a resident percentile
feature_units: mm          # the Phantom's units (the HCRF standardises: the same MS)
ms_min: -2500.0
ms_max: 0.0
ms_calibration_percentile: 5.0
k_min: 0.0
k_max: 250.0
smoothing: 3               # moving average of the gain
discrimination: label_vote # thesis: per motion label, the more similar model; also sum, threshold
cross_validation: trial    # thesis: leave one trial out (subject: leave one subject out)
# the R-LbG subjects replayed (same people, same noise) under other settings, written to options/;
# zero_gain (the negative control, identical to none) is in ch3_small.yaml, where it is cheap
compare_options: [none, zero_gain, max/thesis, max/calibrated, true_layer/pretest]
