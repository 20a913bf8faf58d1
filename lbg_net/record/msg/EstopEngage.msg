# lbg.EstopEngage v1: emergency stop of the whole rig (docs/reliability.md).
std_msgs/Header header
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
string issuer                # who says so (for the log only)
string reason
