# lbg.ParamChange v1: a live parameter change a service accepted and applied (docs/parameters.md).
std_msgs/Header header
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
string service               # its name in the setup
string path                  # dotted key within its params (empty: all of them)
string value_json            # the sub-tree after the change, JSON
string previous_json         # the sub-tree before, JSON
string source                # who asked, as the client declared itself (not authenticated)
