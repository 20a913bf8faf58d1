# lbg.Setpoints v1: HMM-GMR set-points of the steering wheel and the pedal.
std_msgs/Header header
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
float64 steer_rad
float64 steer_rate_rad_s
float64 pedal_rad
float64 pedal_rate_rad_s
