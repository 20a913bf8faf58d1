# What sensor_msgs/JointState has no slot for, of an lbg.WheelPedalState v1.
std_msgs/Header header       # the same header as the JointState beside it
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
uint64 fault                 # bit field, 0 = healthy
