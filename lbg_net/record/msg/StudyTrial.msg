# lbg.StudyTrial v1: a study trial's marker (lbg-net study run, docs/studies.md).
std_msgs/Header header
uint64 seq
float64 stamp_s              # the sender's monotonic clock, s
string study
string subject
string condition
string guidance
string task
string study_phase           # practice | test
uint64 index                 # the trial's place in the subject's schedule
uint64 repetition            # its count within (task, condition)
string phase                 # start | end | aborted
string end_reason            # goal_line | time_limit | key_press, or why it was aborted
