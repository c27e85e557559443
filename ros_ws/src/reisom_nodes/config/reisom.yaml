# Parameters of the reisom nodes in the standard ROS 2 params format (ros2 run ... --ros-args --params-file this).
# Every parameter is declared with a description: `ros2 param describe /reisom_optimizer window_frames`.
/**:
  ros__parameters:
    offline: false            # true: reliable QoS + deep queues everywhere (reisom reconstruct sets it)
reisom_mask:
  ros__parameters:
    backend: cpu              # cpu | foundation | mask=sam2 ...
    config_file: ""           # PerceptionConfig YAML
    use_depth: true
reisom_scene:
  ros__parameters:
    backend: cpu
    cloud_every_frames: 0     # also publish the scene cloud every N frames (0: at the end of the sequence)
reisom_object_model:
  ros__parameters:
    backend: cpu
reisom_object_pose:
  ros__parameters:
    backend: cpu
reisom_hand:
  ros__parameters:
    backend: cpu
    use_depth: true
reisom_optimizer:
  ros__parameters:
    config_file: ""           # ReconstructConfig YAML (empty: the paper's values)
    hand_model: auto          # auto | mano | open
    mano_dir: ""
    window_frames: 0          # > 0: reconstruct every N frames (online use)
    eos_idle_timeout_s: 30.0
    publish_markers: true
