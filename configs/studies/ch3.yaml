# Chapter 3 study protocol (thesis 3.6): femur drilling along a planned path, between
# subjects: 5 expert surgeons without guidance (E-NG), 7 residents with the expert-HCRF
# learning-based guidance (R-LbG), 7 residents without (R-NG); 3 trials each after five
# minutes of familiarisation; time, RMSE to the path, average bone temperature; one-way
# ANOVA with Tukey-Kramer pairs (Table 6). Experts take S01-S05, residents S06-S19
# (assigned to R-LbG / R-NG by the seed). The R-LbG guidance runs on the expert HCRF
# trained on the E-NG and R-NG trials (and its MS range calibrated on the R-NG ones), so
# those groups run first (training).
task: drill
design: between
subjects: 19
seed: 0
conditions:
  - {name: E-NG, guidance: none}
  - {name: R-LbG, guidance: lbg}
  - {name: R-NG, guidance: none}
groups:
  - {name: E-NG, condition: E-NG, subjects: 5, population: expert}
  - {name: R-LbG, condition: R-LbG, subjects: 7, population: resident}
  - {name: R-NG, condition: R-NG, subjects: 7, population: resident}
training: {from_groups: [E-NG, R-NG], before: [R-LbG]}
practice: {trials: 1}
trials_per_condition: 3
end: {goal_line: true, time_limit_s: 120.0, key_press: true}
rest: {between_conditions: false, every_trials: 1, seconds: 30}
analysis:
  metrics: [time_s, rmse_mm, temperature_c]
  design: between
  posthoc: tukey
  title: "Chapter 3: E-NG vs R-LbG vs R-NG (femur drilling)"
simulation: {experiment: ../experiments/ch3.yaml}
