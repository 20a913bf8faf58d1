# lbg.EstopState v1: one output service's e-stop latch, on change and about twice a second.
std_msgs/Header header
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
string service
bool latched
float64 since_s              # the service's monotonic clock, s; 0 when not latched
string engaged_by            # the engage's issuer
uint64 releases_refused      # over the service's life
string last_refusal          # the reason of the last refusal
