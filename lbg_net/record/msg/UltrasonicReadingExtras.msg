# What sensor_msgs/Range has no slot for, of an lbg.UltrasonicReading v1.
std_msgs/Header header
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
float64 distance_m           # as sent (float64; Range.range is float32, +inf when not valid)
float64 angle_rad            # bearing of the nearest obstacle, + left of the heading
bool valid
