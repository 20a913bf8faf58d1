# Learning-based guidance on wheel and pedal (chapter 4), all simulated, loopback.
# A simulated novice drives; inference scores the window every 20 ms and the
# guidance service sends MG-VIC impedance commands rendered by the wheel at 500 Hz.
# Models: `lbg-net demonstrate ch4 --out models` (writes models/inference.yaml),
# then `lbg-net launch configs/sim_guided.yaml`.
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
      operator: {skill: novice, seed: 3, world: worlds/slalom.yaml}
      realtime_priority: 20
  teleop:
    kind: teleop
  robot:
    kind: robot
    driver: sim
    params: {timeout_s: 0.25}
    device: {world: worlds/slalom.yaml}
  inference:
    kind: inference
    params: {spec: ../models/inference.yaml}
  guidance:
    kind: wheel_guidance
    params:
      mode: mg_vic
      wheel: {pedal_gain_scale: 33.06}   # the ch4 experiments' pre-registered g_p (rule.guidance.pedal_gain_scale)
