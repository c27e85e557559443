# A node's report on one run of its work (the optimizer after a reconstruction), so that whoever started the run
# (reisom reconstruct, a user's script) learns the outcome over the graph. Published reliable + transient local.
std_msgs/Header header       # stamp: the last frame of the run's sequence (0 when unknown); frame_id empty
string node                  # the reporting node's name
string status                # "ok" or "error"
string message               # the error, naming the topic/frame/node, when status is "error"
int32 num_frames             # frames in the run
string details_json          # JSON object: losses, timings_s, warnings, hand_model, config (empty when none)
