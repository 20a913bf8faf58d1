# Chapter 3 study, CI size: 2 simulated experts, 2 guided and 2 unguided residents,
# 1 trial each, on the 11 mm shallow head path with a 1.5 mm cortical shell (fast trials).
# Every other setting is the thesis default (see ch3.yaml).
study: ch3
experts: 2
residents_lbg: 2
residents_ng: 2
trials: 1
seed: 3
path: shallow
spacing_m: 0.001
cortical_thickness_m: 0.0015
max_time_s: 40.0
max_iter: 40
ms_range: pretest          # the thesis's pretest recipe (issue 24)
feature_units: mm
pretest_experts: 1
pretest_residents: 1
compare_options: [none, zero_gain, max/thesis]   # the true-layer ablations: tests/study/test_ch3_runtime_path.py and ch3.yaml
