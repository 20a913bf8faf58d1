# Operator station: the haptic steering wheel and gas pedal behind their motor ECU on
# CAN (SocketCAN can0, 500 kbit/s, frames in configs/can/lbg_wheel_pedal.dbc), and the
# teleop mapping. The robot host (robot_host.yaml) and the compute host (guidance,
# inference) run the other services of the same rig, through the router in
# session.connect.
#
# Once per boot (see docs/hardware.md, "CAN"):
#   sudo ip link set can0 type can bitrate 500000 restart-ms 100 up
# Check the ECU answers:
#   lbg-net probe can --config configs/operator_station_can.yaml --service wheel
# Run:
#   lbg-net launch configs/operator_station_can.yaml
rig: rig1
hub: false
session:
  mode: peer
  listen: [tcp/0.0.0.0:7449]
  connect: [tcp/192.168.1.2:7447]   # the lab's Zenoh router (edit)
  multicast: false
services:
  wheel:
    kind: wheel
    driver: can
    restart: on-failure
    params:
      rate_hz: 500                  # one torque frame per cycle (the ECU expects 2 ms)
      fade_s: 0.02
    device:
      bus: {interface: socketcan, channel: can0, bitrate: 500000}
      # dbc: can/lbg_wheel_pedal.dbc  # default: the DBC shipped with lbg-net
      state_timeout_s: 0.05         # no angle frames for this long: fault, zero torque
      heartbeat_timeout_s: 0.1      # no ECU_Status for this long: fault, zero torque
      bus_error_hold_s: 0.2         # stay faulted this long after an error frame / bus-off
      host_heartbeat_hz: 50
      steer_torque_max_nm: 3.0      # hard limits at the device, whatever guidance asks
      pedal_torque_max_nm: 2.0
      stiffness_max: 30.0
      damping_max: 3.0
  teleop:
    kind: teleop
    params:
      rate_hz: 50
      state_timeout_s: 0.1
