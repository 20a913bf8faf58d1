# The chapter 4 protocol with short simulated trials (two-cone tracks, small models):
# the same design as ch4.yaml (20 subjects x NG/SG-VIC/MG-VIC, double balanced Latin
# square), sized for the kill-and-resume test (tests/study/test_protocol_resume.py).
task: drive
design: within
subjects: 20
seed: 0
conditions:
  - {name: NG, guidance: none}
  - {name: SG-VIC, guidance: sg_vic}
  - {name: MG-VIC, guidance: mg_vic}
counterbalancing: {method: balanced_latin_square, seed: 0}
practice: {trials: 0}
trials_per_condition: 1
end: {goal_line: true, time_limit_s: 40.0, key_press: true}
rest: {between_conditions: true, seconds: 60}
analysis:
  metrics: [obstacles_hit_pct, collisions, time_s, closeness_m]
  design: repeated
  posthoc: bonferroni
simulation: {experiment: ../experiments/ch4_protocol_small.yaml}
live:   # as ch4.yaml's, with this protocol's small models (trained once into its store)
  setup: ../sim_study.yaml
  guidance_service: guidance
  mode_param: mode
  world: ../worlds/slalom.yaml
  reset: [robot]
  models: study
