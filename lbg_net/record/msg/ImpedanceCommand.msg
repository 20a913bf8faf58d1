# lbg.ImpedanceCommand v1: 1-D impedance for one device axis, rendered at the servo rate.
# torque = clamp(-stiffness*(angle - setpoint) - damping*(rate - setpoint_rate), +-force_limit)
std_msgs/Header header       # stamp: publish time (wall clock); frame_id: the axis
uint64 seq                   # per-publisher sequence number
float64 stamp_s              # the sender's monotonic clock, s
string axis                  # steer | pedal
float64 stiffness            # N*m/rad
float64 damping              # N*m*s/rad
float64 setpoint_rad
float64 setpoint_rate_rad_s
float64 force_limit          # N*m
float64 valid_until_s        # the sender's monotonic clock, s: fade to zero after it
