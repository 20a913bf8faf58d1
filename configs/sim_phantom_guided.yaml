# Gesture-based adaptive guidance on the simulated stylus (chapter 2), loopback.
# A simulated novice traces the square {down, right, up, left} on the simulated
# Phantom (1 kHz); inference scores the last 5 samples (0.1 s at 50 Hz) under the
# per-gesture HMMs (GS = max_j log P(O | λ_j), eq. 7 -> K, eq. 10, 3-point moving
# average); the guidance service sends HMM-HG path-guidance commands (the local
# piece of the square around the tool) that the device renders at 1 kHz.
# Models: `lbg-net demonstrate ch2 --out models/ch2` (writes inference_hmm.yaml and
# inference_hcrf.yaml), then `lbg-net launch configs/sim_phantom_guided.yaml`.
# HCRF-HG: spec ../models/ch2/inference_hcrf.yaml and mode hcrf.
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
      publish_every: 2            # StylusState at 500 Hz
      realtime_priority: 20       # SCHED_FIFO servo thread; only warns where not permitted
      operator: {task: square, skill: novice, seed: 1, laps: 0}
  inference:
    kind: inference
    params:
      spec: ../models/ch2/inference_hmm.yaml
      rigs: [rig1]
  guidance:
    kind: stylus_guidance
    params:
      mode: hmm
      stylus:
        path: {task: square, side_m: 0.10}   # the operator's square (centre 0, 10 cm)
        segments_before: 1
        segments_after: 3
        valid_for_s: 0.1
        force_limit: 3.3
