"""``reisom import``: a user's recording (video file, image folder, ROS 1/2 bag, DexYCB or HO-3D sequence) into a reisom
input bag, one module per source kind (video, folder, rosbag, dexycb, ho3d), the shared calibration / depth / prompt
handling, and the writer that records how every piece was obtained."""

from reisom_core.io.importers.calibration import Calibration, load_calibration_file, parse_extrinsics, parse_intrinsics
from reisom_core.io.importers.prompt import PromptSpec, prompt_from_flags
from reisom_core.io.importers.registry import KINDS, bag_ready, detect_kind, import_source, mcap_of, open_source
from reisom_core.io.importers.source import ImportOptions, Source, SourceFrame
from reisom_core.io.importers.writer import ImportReport, read_import_metadata, write_import

__all__ = ["Calibration", "ImportOptions", "ImportReport", "KINDS", "PromptSpec", "Source", "SourceFrame",
           "bag_ready", "detect_kind", "import_source", "load_calibration_file", "mcap_of", "open_source",
           "parse_extrinsics", "parse_intrinsics", "prompt_from_flags", "read_import_metadata", "write_import"]
