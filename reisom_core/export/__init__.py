"""Robot-learning outputs of a reconstruction: world-frame trajectory files, robot-hand retargeting, LeRobot
datasets and simulator replays (see docs/export_schema.md for the frames and units)."""

from reisom_core.export.lerobot_dataset import LeRobotEpisode, load_lerobot_dataset, write_lerobot_dataset
from reisom_core.export.mesh_files import read_mesh, write_mesh
from reisom_core.io.export_source import ExportSource, build_export_source, load_export_source
from reisom_core.export.trajectory_file import export_trajectory, read_trajectory, schema_markdown
from reisom_core.export.wrist_frame import mano_root_pose, wrist_pose_from_joints

__all__ = ["ExportSource", "LeRobotEpisode", "build_export_source", "export_trajectory", "load_export_source",
           "load_lerobot_dataset", "mano_root_pose", "read_mesh", "read_trajectory", "schema_markdown",
           "wrist_pose_from_joints", "write_lerobot_dataset", "write_mesh"]
