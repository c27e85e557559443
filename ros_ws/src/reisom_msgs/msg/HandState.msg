# The reconstructed hand at one frame, in header.frame_id (world). Units: m, rad.
std_msgs/Header header
string side
string hand_model
float32[48] hand_pose
float32[10] betas
geometry_msgs/Vector3 transl
float32[63] joints           # 21 x 3, MANO 21-joint order
uint8 stage                  # 0 grasping, 1 interaction
bool observed
