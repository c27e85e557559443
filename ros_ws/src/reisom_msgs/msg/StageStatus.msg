# A live stage's progress (reisom_core.topics.STATUS, /reisom/status): each perception node about once a second,
# the optimizer after each window and run. Units: s, Hz; fractions in [0, 1]; NaN where a figure is unknown.
std_msgs/Header header                  # stamp: the newest frame the stage processed (0: none yet); frame_id empty
string node                             # the reporting node's name
string stage                            # mask, scene, object_model, pose, hand, or optimizer
uint32 frames_processed                 # since the node started
uint32 frames_skipped                   # since the node started (older than a frame it took, or unusable yet)
float32 processed_hz                    # frames processed per second over the last 5 s
float32 busy_fraction                   # the share of the time since the previous status spent processing
int64[] processed_stamps_ns             # frames processed since the previous status
int64[] skipped_stamps_ns               # frames skipped since the previous status
# the optimizer: its reconstruction's coverage of the camera's frames, each stage's, and the latency from a
# frame's arrival to its first hand state
float32 coverage_frame_fraction
float32 coverage_duration_fraction
string[] stage_names                    # the stages whose duration coverage follows
float32[] stage_duration_fraction
uint32 hand_states                      # hand states published so far
float32 latency_median_s
float32 latency_p95_s
float32 latency_max_s
