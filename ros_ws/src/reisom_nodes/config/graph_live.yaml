# `reisom launch ros_ws/src/reisom_nodes/config/graph_live.yaml`: the perception + optimizer nodes on live camera
# topics (a camera driver or `reisom play BAG --rate 1.0` publishes /camera/color/image_raw,
# /camera/depth/image_raw and /camera/color/camera_info; a prompt comes on /reisom/prompt or the ~/set_prompts
# service of reisom_mask). A RealSense or another RGB-D driver: docs/live.md (remapping by launch parameters).
# Live, every perception node works on the newest frame it can take and skips the rest (its rate and skipped
# stamps on /reisom/status and /reisom/report); the optimizer publishes each perceived hand at once, reconstructs
# a window every window_s of stream and the whole stream at its end (or on `~/reconstruct`), interpolating what a
# stage skipped. The stages whose outputs are interpolated (mask, scene, object pose; the object model needs a
# few views) are capped at max_rate_hz so that the hand stage, the one every frame's state comes from, gets the
# cores (2 cores: five greedy stages would each get 0.4 of one); they also run nicer (`nice`, processes mode:
# the node's session's autogroup nice too), so that when the machine is busy the hand stage is served first.
mode: processes
nodes:
  - kind: mask
    nice: 5
    parameters: {use_hands: true, max_rate_hz: 5.0}  # the hands left out of the mask: live, those of the hand
    # stage's nearest frame (the mask does not wait for the hand stage)
  - kind: scene
    nice: 5
    parameters: {max_rate_hz: 5.0}  # camera poses interpolated in between (gaps up to 0.5 s)
  - kind: object_model
    parameters: {overrides: ["object_model.fusion.frames=3"], max_rate_hz: 5.0}  # a model after 3 masked views
    # (live: the pose stage tracks once it has one; fusing took a whole core-second under load). A view costs
    # next to nothing until the fusion, so at the mask stage's rate (5): the model ~1 s after the prompt instead
    # of ~2 s at 2 Hz. Not nicer: a burst at the start that the object pose, the world frame and every window
    # wait for (5 nicer, on a loaded machine it came after the 5 s stream had ended and no window ran)
  - kind: object_pose
    nice: 5
    parameters: {max_rate_hz: 2.0}  # ~270 ms of CPU a frame (ICP): at 2 Hz at most ~0.5 core on an idle machine
    # (5 Hz did not bind: the stage then took a whole core from the hand stage). live_backlog_tracked 3 instead
    # of 8 was tried and dropped: the pose covered 3-27 % of the stream instead of 27-55 % (docs/live.md)
  - kind: hand
    parameters: {overrides: ["hand.mediapipe.max_num_hands=1"]}  # live only: palm detection is skipped while the
    # one hand is tracked (DexYCB: 50 vs 62 ms CPU a frame, hand-stage MPJPE 27.7 vs 28.0 mm; docs/live.md); it
    # can never find a second hand (the live graph follows one hand anyway)
  - kind: optimizer
    parameters: {window_frames: 0, window_s: 0.5, eos_idle_timeout_s: 5.0, window_nice: 0}  # windows at the hand
    # stage's priority: a window's job is 0.2-0.9 s of CPU, at 5 nicer it waited for a core 3-7x that long (the
    # latency after a window closes; docs/live.md); the hand states' rate has the margin (interpolated states)
