# lbg.Similarity v1: skill-model similarity of the operator's last window and the gains
# the modulation gives.
std_msgs/Header header
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
string[] models
float64[] scores             # log-likelihood per model, nats; may be -inf
float64 stiffness            # N*m/rad (wheel) or N/m (stylus)
float64 damping              # N*m*s/rad (wheel) or N*s/m (stylus)
