"""Topic names, message types and QoS intent in one place, so nodes, bags, synth and tests agree."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

QosKind = Literal["sensor", "reliable", "latched"]


@dataclass(frozen=True)
class Topic:
    """A topic of the reisom graph: name, ROS type name and the QoS profile it is published with."""

    name: str
    msgtype: str
    qos: QosKind
    doc: str


RGB = Topic("/camera/color/image_raw", "sensor_msgs/msg/Image", "sensor", "RGB frames, rgb8")
DEPTH = Topic("/camera/depth/image_raw", "sensor_msgs/msg/Image", "sensor",
              "metric depth registered to RGB, 32FC1 (m) or 16UC1 (mm); 0 or NaN invalid")
CAMERA_INFO = Topic("/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", "reliable", "RGB intrinsics")
PROMPT = Topic("/reisom/prompt", "reisom_msgs/msg/ObjectPrompt", "latched",
               "object prompt (box/points) on the first frame where the object is visible")
ESTIMATED_DEPTH = Topic("/reisom/scene/depth", "sensor_msgs/msg/Image", "reliable",
                        "metric depth estimated from RGB by the scene stage (SpatialTrackerV2), registered to RGB, "
                        "32FC1 (m); the depth of RGB-only input")
PROMPT_MASK = Topic("/reisom/prompt/mask", "sensor_msgs/msg/Image", "latched",
                    "optional object mask prompt, mono8 (255 object), stamped like its ObjectPrompt")
OBJECT_MASK = Topic("/reisom/object/mask", "sensor_msgs/msg/Image", "reliable", "object mask, mono8 (255 object)")
SCENE_CLOUD = Topic("/reisom/scene/cloud", "sensor_msgs/msg/PointCloud2", "latched",
                    "scene point cloud in the scene frame (x, y, z float32, rgb)")
TF = Topic("/tf", "tf2_msgs/msg/TFMessage", "reliable", "scene -> camera optical frame, per frame")
TF_STATIC = Topic("/tf_static", "tf2_msgs/msg/TFMessage", "latched", "world -> scene")
OBJECT_MODEL = Topic("/reisom/object/model", "reisom_msgs/msg/ObjectModel", "latched", "object mesh, object frame")
OBJECT_POSE = Topic("/reisom/object/pose", "geometry_msgs/msg/PoseStamped", "reliable",
                    "object pose T_cam_obj in the camera optical frame; NaN orientation = lost track")
HAND_ESTIMATES = Topic("/reisom/hand/estimates", "reisom_msgs/msg/HandEstimateArray", "reliable",
                       "hand estimates, camera optical frame")
HAND_TRAJECTORY = Topic("/reisom/hand/trajectory", "reisom_msgs/msg/ManoTrajectory", "latched",
                        "the reconstruction, world frame")
HAND_STATE = Topic("/reisom/hand/state", "reisom_msgs/msg/HandState", "reliable", "per-frame hand, world frame")
GRASP_EVENT = Topic("/reisom/grasp", "reisom_msgs/msg/GraspEvent", "latched", "grasp frame t*")
MARKERS = Topic("/reisom/viz/markers", "visualization_msgs/msg/MarkerArray", "reliable",
                "hand and object meshes for viewers (Foxglove)")
END_OF_SEQUENCE = Topic("/reisom/end_of_sequence", "std_msgs/msg/Header", "latched",
                        "the player's last stamp: the sequence is complete")
SEQUENCE = Topic("/reisom/sequence", "reisom_msgs/msg/RunReport", "latched",
                 "the player's announcement before the first frame: num_frames, and the frame stamps in "
                 "details_json ({\"stamps_ns\": [...]}), so the optimizer checks it got every frame")

IMPORT_METADATA = "reisom.import"  # mcap metadata record of `reisom import`: source, calibration origin, options

RUN_REPORT = Topic("/reisom/report", "reisom_msgs/msg/RunReport", "latched",
                   "a node's outcome of a run (the optimizer: ok + losses/timings, or the error)")

STATUS = Topic("/reisom/status", "reisom_msgs/msg/StageStatus", "reliable",
               "live: each stage's progress about once a second (processed rate, processed and skipped stamps) and "
               "the optimizer's coverage and latency after each window and run")

RAW_INPUT_TOPICS = (RGB, DEPTH, CAMERA_INFO, PROMPT)
PERCEPTION_TOPICS = (OBJECT_MASK, SCENE_CLOUD, TF, TF_STATIC, OBJECT_MODEL, OBJECT_POSE, HAND_ESTIMATES,
                     ESTIMATED_DEPTH)
RESULT_TOPICS = (HAND_TRAJECTORY, HAND_STATE, GRASP_EVENT, MARKERS)
ALL_TOPICS = (RAW_INPUT_TOPICS + (PROMPT_MASK,) + PERCEPTION_TOPICS + RESULT_TOPICS
              + (END_OF_SEQUENCE, SEQUENCE, RUN_REPORT, STATUS))

# Camera drivers' topic layouts: reisom's RGB-D topic -> the driver's name for it (``reisom launch --camera NAME``
# or ``camera: NAME`` in a graph file remaps every node onto it). Depth must be registered (aligned) to the colour
# image; 16UC1 (mm) and 32FC1 (m) are both read.
CAMERA_LAYOUTS: dict[str, dict[str, str]] = {
    "reisom": {RGB.name: RGB.name, DEPTH.name: DEPTH.name, CAMERA_INFO.name: CAMERA_INFO.name},
    # realsense2_camera 4.x (ROS 2 Jazzy), launched with align_depth.enable:=true (namespace and name "camera")
    "realsense": {RGB.name: "/camera/camera/color/image_raw",
                  DEPTH.name: "/camera/camera/aligned_depth_to_color/image_raw",
                  CAMERA_INFO.name: "/camera/camera/color/camera_info"},
    # the generic depth_image_proc / openni2_camera / astra_camera layout (depth registered to the RGB frame)
    "openni": {RGB.name: "/camera/rgb/image_raw", DEPTH.name: "/camera/depth_registered/image_raw",
               CAMERA_INFO.name: "/camera/rgb/camera_info"},
}

# Frame ids (REP-105 style names).
FRAME_WORLD = "world"  # object-centred, z up (paper supplementary)
FRAME_SCENE = "scene"  # the scene reconstructor's frame
FRAME_CAMERA = "camera_color_optical_frame"
FRAME_OBJECT = "object"


def by_name(name: str) -> Topic:
    for topic in ALL_TOPICS:
        if topic.name == name:
            return topic
    raise KeyError(f"unknown reisom topic {name!r}")
