# What nav_msgs/Odometry has no slot for, of an lbg.RobotState v1.
std_msgs/Header header
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
float64 heading_rad          # unwrapped (the quaternion keeps it modulo 2 pi)
float64 wheel_left_rad_s
float64 wheel_right_rad_s
bool collision
uint64 collisions
bool finished
string stop_reason           # empty while driving
