# `reisom launch ros_ws/src/reisom_nodes/config/graph_live.yaml`: the perception + optimizer nodes on live camera
# topics (a camera driver or `reisom play BAG` publishes /camera/color/image_raw, /camera/depth/image_raw and
# /camera/color/camera_info; a prompt comes on /reisom/prompt or the ~/set_prompts service of reisom_mask).
mode: processes
nodes:
  - kind: mask
  - kind: scene
  - kind: object_model
  - kind: object_pose
  - kind: hand
  - kind: optimizer
    parameters: {window_frames: 0}
