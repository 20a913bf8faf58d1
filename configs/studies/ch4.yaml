# Chapter 4 study protocol (thesis 4.5): 20 participants drive the robot with the haptic
# wheel and pedal through a random slalom track in three modes, within subjects:
# no guidance (NG), SG-VIC, MG-VIC; collisions, completion time and closeness to the
# obstacles; repeated-measures ANOVA with Bonferroni pairs (Table 7).
#   lbg-net study run configs/studies/ch4.yaml --subject S01            # live rig
#   lbg-net study run configs/studies/ch4.yaml --simulated-subjects 20  # simulated people
#   lbg-net study report configs/studies/ch4.yaml
task: drive
design: within
subjects: 20
seed: 0
conditions:
  - {name: NG, guidance: none}
  - {name: SG-VIC, guidance: sg_vic}
  - {name: MG-VIC, guidance: mg_vic}
# 3 conditions: the double balanced Latin square (6 orders), assigned block-wise by seed
counterbalancing: {method: balanced_latin_square, seed: 0}
# thesis: ten minutes of familiarisation driving; here one practice drive without guidance
practice: {trials: 1, condition: NG}
trials_per_condition: 1          # thesis: "a random track" per mode
end: {goal_line: true, time_limit_s: 90.0, key_press: true}
rest: {between_conditions: true, seconds: 60}
analysis:
  metrics: [obstacles_hit_pct, collisions, time_s, closeness_m]
  design: repeated
  posthoc: bonferroni
  title: "Chapter 4: NG vs SG-VIC vs MG-VIC (wheel and pedal, random tracks)"
simulation: {experiment: ../experiments/ch4.yaml}
# live: the simulated rig of configs/sim_study.yaml (a cued simulated novice, the robot reset
# to the start before each trial, the models this study trains into its store's models/)
live:
  setup: ../sim_study.yaml
  guidance_service: guidance
  mode_param: mode
  world: ../worlds/slalom.yaml
  reset: [robot]
  models: study
