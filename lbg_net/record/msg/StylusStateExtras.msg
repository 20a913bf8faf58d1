# What sensor_msgs/JointState has no slot for, of an lbg.StylusState v2.
std_msgs/Header header
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
uint64 buttons               # bit field
uint64 fault                 # bit field, 0 = healthy
float64 tank_j               # energy left in the renderer's passivity tank, J (-1: no tank)
