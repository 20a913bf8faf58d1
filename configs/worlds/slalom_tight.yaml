# A tighter slalom: the cones stand closer to the line through the gaps, so a
# late or wandering driver hits them.
name: slalom_tight
start: [0.0, 0.0, 0.0]
goal_x_m: 9.0
robot_radius_m: 0.18
circles:
  - [2.0, 0.25, 0.3]
  - [4.0, -0.25, 0.3]
  - [6.0, 0.25, 0.3]
  - [7.8, -0.25, 0.25]
segments:
  - [-1.0, 1.2, 10.0, 1.2]
  - [-1.0, -1.2, 10.0, -1.2]
route:
  - [0.0, 0.0]
  - [1.0, -0.3]
  - [2.0, -0.62]
  - [3.0, 0.0]
  - [4.0, 0.62]
  - [5.0, 0.0]
  - [6.0, -0.62]
  - [7.0, -0.1]
  - [7.8, 0.55]
  - [8.5, 0.2]
  - [9.5, 0.0]
  - [11.0, 0.0]
