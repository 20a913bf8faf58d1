# A corridor narrower than the robot (walls 0.3 m apart, robot 0.36 m wide): every
# run scrapes the walls, so at least one collision is counted. (A cone on the route
# no longer does: the simulated driver sees obstacles and plans around them.)
name: blocked
start: [0.0, 0.0, 0.0]
goal_x_m: 3.0
robot_radius_m: 0.18
segments:
  - [-1.0, 0.15, 5.0, 0.15]
  - [-1.0, -0.15, 5.0, -0.15]
route:
  - [0.0, 0.0]
  - [3.5, 0.0]
  - [5.0, 0.0]
