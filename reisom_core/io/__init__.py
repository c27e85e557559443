"""Bag I/O (mcap via rosbags types, no rclpy), message conversions, result files and atomic file output."""

from reisom_core.io import cdr, convert
from reisom_core.io.atomic import atomic_open, atomic_write_bytes, atomic_write_json, atomic_write_npz, atomic_write_text
from reisom_core.io.bag_reader import BagReader, RawMessage, TopicInfo
from reisom_core.io.bag_writer import BagWriter
from reisom_core.io.messages import new_msg
from reisom_core.io.typestore import msg_class, msg_definition, reisom_msg_dir, type_hash, typestore

__all__ = ["BagReader", "BagWriter", "RawMessage", "TopicInfo", "atomic_open", "atomic_write_bytes",
           "atomic_write_json", "atomic_write_npz", "atomic_write_text", "cdr", "convert", "msg_class",
           "msg_definition", "new_msg", "reisom_msg_dir", "type_hash", "typestore"]
