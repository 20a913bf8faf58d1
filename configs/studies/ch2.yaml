# Chapter 2 study protocol (thesis 2.4-2.5): subjects trace the MIS tasks with the Phantom
# stylus in four guidance modes, within subjects: NHG, CS-HG (K = 118 N/m), HMM-HG and
# HCRF-HG; both tasks (square: TC Low, peg: TC Medium) per subject, the task as a second
# within factor (the thesis ran them with different subjects; see docs/chapter2.md).
# Metrics: completion time, path length, N-MS, AAE, RMSE; two-way repeated-measures ANOVA.
task: stylus
design: within
subjects: 18
seed: 0
tasks: [square, peg]
conditions:
  - {name: NHG, guidance: none}
  - {name: CS-HG, guidance: constant, params: {constant_stiffness: 118.0}}
  - {name: HMM-HG, guidance: hmm}
  - {name: HCRF-HG, guidance: hcrf}
# 4 conditions: a balanced Latin square (4 orders), the same order in both tasks
counterbalancing: {method: balanced_latin_square, seed: 0}
# thesis: "Every subject had five minutes to get familiar with the setup"
practice: {trials: 1, condition: NHG}
trials_per_condition: 1
end: {goal_line: true, time_limit_s: 60.0, key_press: true}
rest: {between_conditions: true, seconds: 30}
analysis:
  metrics: [time_s, path_length_m, n_ms, aae_deg, rmse_mm]
  design: repeated
  posthoc: bonferroni
  second_factor: task
  title: "Chapter 2: NHG vs CS-HG vs HMM-HG vs HCRF-HG, square and peg tasks"
simulation: {experiment: ../experiments/ch2.yaml}
live: {setup: ../sim_phantom_guided.yaml, guidance_service: guidance, mode_param: mode, params_path: stylus}
