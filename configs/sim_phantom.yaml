# Simulated haptic stylus on one machine (loopback, peer mode): a simulated novice
# traces the square task {down, right, up, left} of thesis ch. 2 on the simulated
# Phantom (eq. 3 at 1 kHz); the guidance service runs in mode none (no force).
# `lbg-net launch configs/sim_phantom.yaml`
rig: rig1
session:
  mode: client      # of the launcher's hub, a router on loopback (lbg_net/ops/launch.py)
  listen: []
  multicast: false
services:
  phantom:
    kind: phantom
    driver: sim
    params:
      rate_hz: 1000
      late_threshold_s: 0.0005
      publish_every: 2            # StylusState at 500 Hz
      realtime_priority: 20       # SCHED_FIFO servo thread; only warns where not permitted
      operator: {task: square, skill: novice, seed: 1, laps: 0}
    device:
      mass_kg: [0.08, 0.08, 0.08]
      damping_ns_m: [1.0, 1.0, 1.0]
  guidance:
    kind: stylus_guidance
    params:
      mode: none
