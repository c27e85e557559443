# A scene-aligned MANO trajectory (the reconstruction). Frame: header.frame_id (world: object-centred, z up).
# Published reliable + transient local. Arrays are row-major over frames. Units: m, rad, s.
std_msgs/Header header
string side                            # "right" or "left"
string hand_model                      # "mano" or "open"
float32[10] betas
builtin_interfaces/Time[] stamps       # T image stamps
float32[] hand_pose                    # T x 48 axis-angle (global orientation in the world frame + 15 joints)
float32[] transl                       # T x 3 MANO translation in the world frame, m
float32[] joints                       # T x 21 x 3 joints in the world frame, m, MANO 21-joint order
uint8[] stage                          # T labels: 0 grasping (approach), 1 interaction
bool[] observed                        # T: the hand estimator saw the hand in this frame
int32 grasp_frame                      # t* (index into stamps); -1 when the object never moves
geometry_msgs/Pose[] object_poses      # T poses T_world_obj
string object_id
