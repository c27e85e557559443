# A prompt for the mask stage (as isaac_ros SAM2 AddObjects): a box and/or points for one object id.
# Coordinates in pixels of the image stamped header.stamp (frame_id: camera optical frame).
std_msgs/Header header
string object_id
bool has_box
float32[4] box               # x0, y0, x1, y1 px
float32[] points             # N x (u, v) px, row-major
int8[] point_labels          # N labels: 1 foreground, 0 background
