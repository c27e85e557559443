# All hand estimates for one image. header.stamp equals the image stamp; frame_id the camera optical frame.
std_msgs/Header header
HandEstimate[] hands
