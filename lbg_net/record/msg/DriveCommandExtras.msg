# What geometry_msgs/Twist has no slot for, of an lbg.DriveCommand v1.
std_msgs/Header header
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
