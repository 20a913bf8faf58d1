# What sensor_msgs/JointState has no slot for, of an lbg.WheelPedalState v2.
std_msgs/Header header       # the same header as the JointState beside it
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
uint64 fault                 # bit field, 0 = healthy
float64 steer_tank_j         # energy left in the steer axis's passivity tank, J (-1: no tank)
float64 pedal_tank_j         # the pedal axis's, J (-1: no tank)
