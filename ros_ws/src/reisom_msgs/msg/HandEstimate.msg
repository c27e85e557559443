# One hand estimate for one image, from a hand estimator (HaPTIC, MediaPipe + IK, ...).
# Frame: header.frame_id is the camera optical frame (REP-103: x right, y down, z forward). Units: m, rad, px.
std_msgs/Header header
string side                  # "right" or "left"
bool valid                   # false: no hand detected in this image (other fields undefined)
float32 confidence           # 0..1
string hand_model            # "mano" or "open" (the parameter space of hand_pose/betas)
float32[48] hand_pose        # axis-angle: global orientation (3) then 15 MANO joints (45), rad
float32[10] betas            # shape coefficients
geometry_msgs/Vector3 transl # MANO translation in the camera frame, m
float32[63] joints           # 21 joints x (x, y, z) in the camera frame, m, MANO 21-joint order
float32[42] keypoints_2d     # 21 joints x (u, v), px; NaN where unknown
string source                # estimator name, e.g. "haptic", "mediapipe_ik", "synth:haptic_like"
