# What sensor_msgs/JointState has no slot for, of an lbg.StylusState v1.
std_msgs/Header header
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
uint64 buttons               # bit field
uint64 fault                 # bit field, 0 = healthy
