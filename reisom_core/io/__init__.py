"""Bag I/O (mcap via rosbags types, no rclpy), message conversions, result files and atomic file output."""

from reisom_core.io import cdr, convert
from reisom_core.io.atomic import atomic_open, atomic_write_bytes, atomic_write_json, atomic_write_npz, atomic_write_text
from reisom_core.io.bag_info import bag_info, format_bag_info
from reisom_core.io.bag_reader import BagReader, RawMessage, TopicInfo
from reisom_core.io.bag_writer import BagWriter
from reisom_core.io.messages import new_msg
from reisom_core.io.result_bag import read_result_bag, result_messages, write_result_topics
from reisom_core.io.results import ResultFiles, load_result, write_result_dir
from reisom_core.io.sequence_bag import (RawFrames, read_perception_sequence, read_raw_frames,
                                         require_stage_topics, write_perception_sequence, write_raw_frames)
from reisom_core.io.typestore import msg_class, msg_definition, reisom_msg_dir, type_hash, typestore

__all__ = ["BagReader", "BagWriter", "RawFrames", "RawMessage", "ResultFiles", "TopicInfo", "atomic_open",
           "atomic_write_bytes", "atomic_write_json", "atomic_write_npz", "atomic_write_text", "bag_info", "cdr",
           "convert", "format_bag_info", "load_result", "msg_class", "msg_definition", "new_msg",
           "read_perception_sequence", "read_raw_frames", "read_result_bag", "reisom_msg_dir",
           "require_stage_topics", "result_messages", "type_hash", "typestore", "write_perception_sequence",
           "write_raw_frames", "write_result_dir", "write_result_topics"]
