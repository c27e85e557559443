# The grasp frame t* detected from object motion (paper sec. 3.3.1), or a release.
std_msgs/Header header       # stamp of frame t*; frame_id world
string object_id
string event                 # "grasp", "release" or "none" (object never moved)
int32 frame_index
float64 translation_threshold_m
float64 rotation_threshold_rad
