# Chapter 4 simulated study: NG vs SG-VIC vs MG-VIC (thesis Table 7), on the tight slalom (cones close to the line through the gaps).
# lbg-net experiment configs/experiments/ch4.yaml   (trains models first, ~2 min, then ~1 min of trials)
study: ch4
world: ../worlds/slalom_tight.yaml
subjects: 20
seed: 0
training: {demonstrations: 8}
guidance: {pedal_gain_scale: 10.0}
