# Chapter 2, experiment 1 only (simulated): 16 subjects trace the 10 cm square
# {down, right, up, left} in NHG / CS-HG / HMM-HG; repeated-measures ANOVA +
# Bonferroni (Table 1). Models are trained in the run (see ch2.yaml) or taken from
# models_dir (e.g. a `lbg-net demonstrate ch2 --out DIR` folder).
#   lbg-net experiment configs/experiments/ch2_exp1.yaml --out results/ch2_exp1
study: ch2
subjects: 16
trials: 1
seed: 1
tasks: [square]
square_side_m: 0.10
modes: [NHG, CS-HG, HMM-HG]
skill_low: 0.0
skill_high: 0.4
training:
  calibration: pretest   # the thesis's pretest recipe (issue 24)
  feature_units: mm
passivity: none         # the thesis's renderer
