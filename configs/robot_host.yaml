# Robot host: the robot proxy next to the real DaNI (sbRIO) on the robot's network.
# Start it on the robot-side computer with
#   lbg-net launch configs/robot_host.yaml --only robot
# after checking the link with
#   lbg-net probe udp --config configs/robot_host.yaml     (see docs/hardware.md)
# The operator station and compute host run the other services of the same rig
# and reach this one through the Zenoh router named in session.connect.
rig: rig1
hub: false
session:
  mode: peer
  listen: [tcp/0.0.0.0:7448]
  connect: [tcp/192.168.1.2:7447]   # the lab's Zenoh router (edit)
  multicast: false
services:
  robot:
    kind: robot
    driver: udp
    restart: on-failure
    params:
      rate_hz: 50
      timeout_s: 0.25               # drive commands older than this stop the robot
      watch: [wheel]                # the operator station's wheel/pedal service must be alive
      max_linear_m_s: 0.6
      max_angular_rad_s: 2.5
    device:
      host: 192.168.1.10            # the sbRIO's static IP (edit)
      port: 9750                    # UDP port the LabVIEW program listens on
      bind_host: 0.0.0.0
      bind_port: 9751               # fixed, so the robot-side firewall rule can name it
      link_timeout_s: 0.25          # no valid feedback for this long: fault, zero output
      deadman_s: 0.25               # the robot stops its motors itself after this
      odometry: true                # dead-reckon the pose if the robot sends none
      kinematics: {wheel_radius_m: 0.05, track_width_m: 0.37, expansion: 1.5, max_wheel_rad_s: 14.0}
