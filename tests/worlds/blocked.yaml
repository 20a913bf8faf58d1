# A cone sits on the route: every run through here collides at least once.
name: blocked
start: [0.0, 0.0, 0.0]
goal_x_m: 3.0
robot_radius_m: 0.18
circles:
  - [1.5, 0.0, 0.1]
route:
  - [0.0, 0.0]
  - [1.5, 0.0]
  - [3.5, 0.0]
  - [5.0, 0.0]
