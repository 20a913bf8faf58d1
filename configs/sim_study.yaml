# The live study setup of the chapter 4 protocols (configs/studies/ch4.yaml, ch4_small.yaml),
# all simulated, loopback: `lbg-net study run configs/studies/ch4_small.yaml --subject S01`.
# A simulated novice on the wheel and pedal waits for each trial's start marker and drives
# the slalom to the goal line (operator cue: study); before each trial the study resets the
# simulated robot to the world's start (its live `episode`, the protocol's live.reset);
# inference scores the window every 20 ms and the guidance service renders the condition's
# mode (switched live by the study: none / sg_vic / mg_vic).
# Models: the protocol's `live.models: study` trains them once into the study's store
# (results/studies/<name>/models/, the simulated executor's training) and puts them into
# the session's copy of this setup (sessions/<subject>-<UTC>-setup.yaml); the spec below is
# where that training lands for ch4.yaml run from the repository root, so this file can
# also be launched on its own after a study run. The viewer saves the session's view to
# sessions/<subject>-<UTC>.rrd (the path below is replaced there).
rig: rig1
session:
  mode: client      # of the launcher's hub, a router on loopback (lbg_net/ops/launch.py)
  listen: []
  multicast: false
services:
  wheel:
    kind: wheel
    driver: sim
    params:
      rate_hz: 500
      operator: {skill: novice, seed: 3, world: worlds/slalom.yaml, cue: study}
  teleop:
    kind: teleop
  robot:
    kind: robot
    driver: sim
    params: {timeout_s: 0.25}
    device: {world: worlds/slalom.yaml}
  inference:
    kind: inference
    params: {spec: ../results/studies/ch4/models/inference.yaml}
  guidance:
    kind: wheel_guidance
    params:
      mode: none    # the study sets each condition's mode before its trial
      wheel: {pedal_gain_scale: 33.06}   # the ch4 experiments' pre-registered g_p (rule.guidance.pedal_gain_scale)
  viewer:
    kind: viewer
    required: false
    params:
      sink: save
      save: ~/lbg_recordings/rig1-study.rrd
      world: worlds/slalom.yaml
      display: {max_rate_hz: 20, map_rate_hz: 10}
