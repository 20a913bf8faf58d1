# Any lbg message type without a ROS 2 mapping of its own: the exporter's generic fallback
# (docs/recording.md). Every field is kept, as the JSON object the json export writes.
std_msgs/Header header
string schema                # the lbg schema name, lbg.<Type>
uint32 version               # its version
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
string fields_json           # every field of the message, a JSON object (non-finite floats: null)
