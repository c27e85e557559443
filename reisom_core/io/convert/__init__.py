"""Conversions between reisom_core types / numpy and ROS messages (rosbags classes out; any duck-typed message in)."""

from reisom_core.io.convert.camera import check_image_size, intrinsics_to_msg, msg_to_intrinsics
from reisom_core.io.convert.cloud import cloud_to_points, pack_rgb, points_to_cloud, unpack_rgb
from reisom_core.io.convert.geometry import (StampedTransform, T_to_pose, T_to_pose_stamped, T_to_tf_message,
                                             T_to_transform_stamped, is_lost, lost_T, matrix_from_quat_xyzw,
                                             pose_stamped_to_T, pose_to_T, quat_xyzw_from_matrix, tf_message,
                                             tf_message_to_transforms, transform_stamped_to_T)
from reisom_core.io.convert.hand import (HandFrame, hand_estimates_to_msg, hand_frame_from_observations,
                                         hand_frame_to_msg, hand_observations_from_frames, msg_to_hand_estimates,
                                         msg_to_hand_frame)
from reisom_core.io.convert.image import (depth_to_msg, image_to_msg, mask_to_msg, msg_to_array, msg_to_depth,
                                          msg_to_mask, msg_to_rgb, rgb_to_msg)
from reisom_core.io.convert.markers import (delete_all_marker, hand_object_markers, marker_array,
                                            marker_to_triangles, mesh_marker)
from reisom_core.io.convert.object import (ObjectMesh, msg_to_object_model, object_mesh_from_observations,
                                           object_model_to_msg)
from reisom_core.io.convert.prompt import PromptData, msg_to_prompt, prompt_to_msg
from reisom_core.io.convert.result import (GraspEventData, HandStateFrame, grasp_event_to_msg,
                                           hand_state_frame_to_msg, hand_state_to_msg, msg_to_grasp_event,
                                           msg_to_hand_state, result_to_trajectory_msg, trajectory_msg_to_result)
from reisom_core.io.convert.stamps import (header, header_stamp_ns, ns_to_seconds, ns_to_stamp, seconds_to_ns,
                                           stamp_to_ns)

__all__ = ["check_image_size", "cloud_to_points", "delete_all_marker", "depth_to_msg", "grasp_event_to_msg",
           "GraspEventData", "hand_estimates_to_msg", "hand_frame_from_observations", "hand_frame_to_msg",
           "hand_object_markers", "hand_observations_from_frames", "hand_state_frame_to_msg", "hand_state_to_msg",
           "HandFrame", "HandStateFrame", "header", "header_stamp_ns", "image_to_msg", "intrinsics_to_msg", "is_lost",
           "lost_T", "marker_array", "marker_to_triangles", "mask_to_msg", "matrix_from_quat_xyzw", "mesh_marker",
           "msg_to_array", "msg_to_depth", "msg_to_grasp_event", "msg_to_hand_estimates", "msg_to_hand_frame",
           "msg_to_hand_state", "msg_to_intrinsics", "msg_to_mask", "msg_to_object_model", "msg_to_prompt",
           "msg_to_rgb", "ns_to_seconds", "ns_to_stamp", "object_mesh_from_observations", "object_model_to_msg",
           "ObjectMesh", "pack_rgb", "points_to_cloud", "pose_stamped_to_T", "pose_to_T", "prompt_to_msg",
           "PromptData", "quat_xyzw_from_matrix", "result_to_trajectory_msg", "rgb_to_msg", "seconds_to_ns",
           "stamp_to_ns", "StampedTransform", "T_to_pose", "T_to_pose_stamped", "T_to_tf_message",
           "T_to_transform_stamped", "tf_message", "tf_message_to_transforms", "trajectory_msg_to_result",
           "transform_stamped_to_T", "unpack_rgb"]
