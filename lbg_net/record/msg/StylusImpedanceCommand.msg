# lbg.StylusImpedanceCommand v1: path guidance for a stylus, f = -K (x - x_d) - B v,
# x_d the closest point of the path to the tool tip (device frame).
std_msgs/Header header       # stamp: publish time (wall clock); frame_id: the device frame
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
float64 stiffness            # N/m
float64 damping              # N*s/m
float64 force_limit          # N
float64 valid_until_s        # the sender's monotonic clock, s
geometry_msgs/Point[] path   # m, the local piece of the reference path
