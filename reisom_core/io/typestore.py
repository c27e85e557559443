"""The rosbags type store reisom serializes with: ROS 2 Jazzy's standard types plus reisom_msgs and tf2_msgs.

The reisom_msgs definitions are read from the installed package (``<sys.prefix>/share/reisom_msgs/msg``) or,
in a source checkout, from ``ros_ws/src/reisom_msgs/msg``; the store is built once per process and cached.
"""

from __future__ import annotations

import functools
import logging
import sys
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from reisom_core.errors import InputError, ReisomError

_log = logging.getLogger(__name__)

REISOM_PACKAGE = "reisom_msgs"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
_TF_MESSAGE_DEF = "geometry_msgs/TransformStamped[] transforms\n"


def _msg_texts(directory: Path) -> dict[str, str]:
    return {p.name: p.read_text(encoding="utf-8") for p in sorted(directory.glob("*.msg"))}


def _candidate_msg_dirs() -> list[Path]:
    repo_dir = Path(__file__).resolve().parents[2] / "ros_ws" / "src" / REISOM_PACKAGE / "msg"
    return [Path(sys.prefix) / "share" / REISOM_PACKAGE / "msg", repo_dir]


def reisom_msg_files() -> dict[str, Path]:
    """Type stem -> .msg file of every reisom_msgs message: the installed package's files first (rclpy's
    typesupport was built from them), plus any the source tree adds; a warning names files where the two copies
    differ or the source has new ones (the package needs a rebuild)."""
    candidates = _candidate_msg_dirs()
    found = [c for c in candidates if c.is_dir() and any(c.glob("*.msg"))]
    if not found:
        raise ReisomError("reisom_msgs message definitions not found; looked in "
                          + " and ".join(str(c) for c in candidates)
                          + " (install reisom_msgs or run from a source checkout)")
    files: dict[str, Path] = {}
    for directory in found:
        for path in sorted(directory.glob("*.msg")):
            files.setdefault(path.stem, path)
    if len(found) == 2:
        installed, source = _msg_texts(found[0]), _msg_texts(found[1])
        stale = sorted(name for name, text in source.items() if installed.get(name) != text)
        if stale:
            _log.warning("reisom_msgs installed in %s is older than the source tree for %s: rebuild reisom_msgs "
                         "(make install)", found[0], ", ".join(stale))
    return files


def reisom_msg_dir() -> Path:
    """The primary directory of reisom_msgs' ``.msg`` files (installed package first, then the source tree)."""
    return next(iter(reisom_msg_files().values())).parent


@functools.lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The process-wide type store: ``Stores.ROS2_JAZZY`` + every reisom_msgs message + tf2_msgs/TFMessage."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for stem, path in sorted(reisom_msg_files().items()):
        name = f"{REISOM_PACKAGE}/msg/{stem}"
        try:
            types.update(get_types_from_msg(path.read_text(encoding="utf-8"), name))
        except Exception as exc:  # rosbags raises its own parser errors; name the file instead
            raise ReisomError(f"cannot parse message definition {path}: {exc}") from exc
    if TF_MESSAGE not in store.fielddefs:
        types.update(get_types_from_msg(_TF_MESSAGE_DEF, TF_MESSAGE))
    store.register(types)
    return store


def reisom_typenames() -> list[str]:
    """Type names of the reisom_msgs messages, e.g. ``reisom_msgs/msg/HandEstimate``, sorted."""
    return sorted(name for name in typestore().fielddefs if name.startswith(f"{REISOM_PACKAGE}/msg/"))


def has_type(typename: str) -> bool:
    return typename in typestore().fielddefs


def msg_class(typename: str) -> type:
    """The rosbags dataclass of ``typename`` (``sensor_msgs/msg/Image``); InputError when unknown."""
    store = typestore()
    try:
        return store.types[typename]
    except KeyError:
        raise InputError(f"unknown message type {typename!r} (not in the ROS 2 Jazzy store nor reisom_msgs)") from None


@functools.lru_cache(maxsize=None)
def msg_definition(typename: str) -> str:
    """The ros2msg text of ``typename`` with its dependencies appended (``===`` / ``MSG: pkg/Name`` blocks),
    as rosbag2 and rosbags write mcap schemas."""
    if not has_type(typename):
        raise InputError(f"unknown message type {typename!r} (not in the ROS 2 Jazzy store nor reisom_msgs)")
    text, _ = typestore().generate_msgdef(typename, ros_version=2)
    return text


@functools.lru_cache(maxsize=None)
def type_hash(typename: str) -> str:
    """The RIHS01 type hash of ``typename`` (``RIHS01_<sha256 hex>``), as rosidl computes it."""
    if not has_type(typename):
        raise InputError(f"unknown message type {typename!r} (not in the ROS 2 Jazzy store nor reisom_msgs)")
    return typestore().hash_rihs01(typename)
