# lbg.Health v1: a service's health, about twice a second.
std_msgs/Header header
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
string service
string state                 # starting | running | estop | fault | stopping
float64 rate_hz
uint64 cycles
uint64 late_cycles
float64 max_late_s
float64 p99_late_s
string[] rejected_keys       # <key>:<kind> of dropped inputs
uint64[] rejected_counts     # one per key
string detail
