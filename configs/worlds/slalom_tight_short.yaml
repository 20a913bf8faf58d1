# The first three cones of slalom_tight (same geometry), goal after the third:
# a ~20 s drive for the closed-loop guidance test over Zenoh.
name: slalom_tight_short
start: [0.0, 0.0, 0.0]
goal_x_m: 7.0
robot_radius_m: 0.18
circles:
  - [2.0, 0.25, 0.3]
  - [4.0, -0.25, 0.3]
  - [6.0, 0.25, 0.3]
segments:
  - [-1.0, 1.2, 9.0, 1.2]
  - [-1.0, -1.2, 9.0, -1.2]
route:
  - [0.0, 0.0]
  - [1.0, -0.3]
  - [2.0, -0.62]
  - [3.0, 0.0]
  - [4.0, 0.62]
  - [5.0, 0.0]
  - [6.0, -0.62]
  - [7.0, -0.1]
  - [8.0, 0.0]
  - [9.0, 0.0]
