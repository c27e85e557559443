"""``reisom export npz|json``: the reconstruction as one world-frame trajectory file plus its schema document.

The fields, their shapes, frames and units are listed once in ``FIELDS``; the same table renders the markdown
schema written beside each export (and kept in docs/export_schema.md) and the JSON schema of the json format.
``read_trajectory`` reads either format back into the same dict of numpy arrays.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reisom_core.errors import InputError
from reisom_core.io.atomic import atomic_write_npz, atomic_write_json, atomic_write_text
from reisom_core.export.mesh_files import write_mesh
from reisom_core.io.export_source import ExportSource
from reisom_core.export.wrist_frame import mano_root_pose, wrist_pose_from_joints
from reisom_core.geometry import se3
from reisom_core.hand.joints import MANO21_TO_MEDIAPIPE, MEDIAPIPE_JOINT_NAMES

FORMAT = "reisom.trajectory"
VERSION = 1


@dataclass(frozen=True)
class Field:
    name: str
    shape: str
    dtype: str  # float64 | int64 | bool | str
    frame: str
    unit: str
    doc: str
    optional: bool = False


FIELDS: tuple[Field, ...] = (
    Field("format", "()", "str", "-", "-", f"always '{FORMAT}'"),
    Field("version", "()", "int64", "-", "-", f"schema version ({VERSION})"),
    Field("sequence", "()", "str", "-", "-", "name of the reconstructed sequence"),
    Field("stamps_s", "(T,)", "float64", "-", "s", "frame timestamps (the input camera's stamps)"),
    Field("frame_index", "(T,)", "int64", "-", "-", "index of each frame in the input video"),
    Field("hand_side", "()", "str", "-", "-", "'right' or 'left'"),
    Field("hand_model", "()", "str", "-", "-", "'mano' (MANO_{RIGHT,LEFT}.pkl) or 'open' (reisom's procedural hand "
          "in MANO's parameterisation); the MANO parameters below need that model to be re-posed"),
    Field("hand_pose", "(T, 48)", "float64", "world", "rad",
          "MANO full axis-angle pose: global orientation (3) then 15 finger joints (45) in MANO joint order; "
          "flat-hand-mean convention (zero = flat hand)"),
    Field("betas", "(10,)", "float64", "-", "-", "MANO shape coefficients"),
    Field("transl", "(T, 3)", "float64", "world", "m",
          "MANO translation: vertices = LBS(hand_pose, betas) + transl, the global rotation turning about "
          "root_joint_rest"),
    Field("root_joint_rest", "(3,)", "float64", "MANO template", "m",
          "rest-pose wrist joint of this shape (the centre of MANO's global rotation); needed to re-express the "
          "MANO parameters in another frame"),
    Field("joint_names", "(21,)", "str", "-", "-", "names of the joints, MediaPipe order"),
    Field("joints_world", "(T, 21, 3)", "float64", "world", "m",
          "hand joints in MediaPipe order: 0 wrist, 1-4 thumb CMC/MCP/IP/tip, 5-8 index MCP/PIP/DIP/tip, "
          "9-12 middle, 13-16 ring, 17-20 pinky (the order dex-retargeting and MediaPipe use)"),
    Field("T_world_wrist", "(T, 4, 4)", "float64", "world <- wrist", "m",
          "the wrist frame (see 'Wrist frame'): origin at the wrist joint, z wrist->middle MCP, x out of the palm, "
          "y = z x x (right hand: toward the thumb; left hand: toward the pinky)"),
    Field("T_world_mano_root", "(T, 4, 4)", "float64", "world <- mano_root", "m",
          "MANO's root frame: rotation = axis_angle(hand_pose[:, :3]), origin = posed wrist joint"),
    Field("T_mano_root_wrist", "(4, 4)", "float64", "mano_root <- wrist", "m",
          "constant offset from MANO's root frame to the wrist frame (depends on the shape only)"),
    Field("observed", "(T,)", "bool", "-", "-", "the hand estimator saw the hand in this frame (else the pose is "
          "the optimizer's completion)"),
    Field("frame_valid", "(T,)", "bool", "-", "-", "the frame passed the reconstruction's per-frame quality checks "
          "(see frame_flags); exports refuse invalid frames unless cut (--invalid-frames cut) or kept (keep)"),
    Field("frame_flags", "(T,)", "int64", "-", "-", "why a frame is not valid, bits: 1 hand unobserved (completed "
          "far from any observation), 2 object pose lost likewise, 4 wrist jump; 0 = valid"),
    Field("stage", "(T,)", "int64", "-", "-", "0 = grasping (approach, up to and including grasp_frame), "
          "1 = interaction"),
    Field("grasp_frame", "()", "int64", "-", "-", "t*, the first frame the object is held; -1 if it never moves"),
    Field("T_world_obj", "(T, 4, 4)", "float64", "world <- obj", "m", "object pose per frame"),
    Field("object_mesh", "()", "str", "obj", "m", "file name of the object mesh (beside this file, object frame); "
          "'' when no mesh was reconstructed"),
    Field("T_world_cam", "(T, 4, 4)", "float64", "world <- cam", "m",
          "camera pose per frame; cam is the optical frame (x right, y down, z forward)"),
    Field("T_world_scene", "(4, 4)", "float64", "world <- scene", "m",
          "the scene reconstructor's frame in world"),
    Field("K", "(3, 3)", "float64", "cam", "px", "camera intrinsics (pinhole, undistorted)", optional=True),
    Field("image_size", "(2,)", "int64", "-", "px", "image width, height", optional=True),
    Field("vertices_world", "(T, V, 3)", "float64", "world", "m", "hand mesh vertices (--vertices)", optional=True),
    Field("hand_faces", "(F, 3)", "int64", "-", "-", "hand mesh triangles (--vertices)", optional=True),
)
FIELD_BY_NAME = {f.name: f for f in FIELDS}

WRIST_FRAME_DOC = """\
## Wrist frame (`T_world_wrist`)

The most common confusion when a hand trajectory drives a robot hand is the wrist frame. reisom defines it from
the joints of each frame (both hands, a right-handed frame, metres):

- origin: the wrist joint (`joints_world[:, 0]`);
- **+z**: from the wrist to the middle-finger MCP joint (`joints_world[:, 9]`): "wrist -> fingertips";
- **+x**: the palm normal, out of the palm (the side that grasps), computed as
  `(index_MCP - wrist) x (pinky_MCP - wrist)` for a right hand (negated for a left hand) and made orthogonal to z;
- **+y** = z x x: for a right hand it points from the pinky side toward the thumb side; for a left hand from the
  thumb side toward the pinky side (the mirrored hand keeps a right-handed frame, so y mirrors).

The axes are assigned as in the base links of the dex-urdf Allegro and LEAP hands (x out of the palm, y toward the
thumb, z along the fingers; Ability, Inspire and Schunk bases are turned 90 deg about z, thumb along -x). A robot's
base still sits at its own offset from the human wrist: `reisom export retarget` solves for it and exports the
robot's own `T_world_robot_wrist`. MANO's own root frame
(`T_world_mano_root`, the rotation of `hand_pose[:, :3]` placed at the wrist joint) is *not* this frame: its axes
are those of the MANO template, not anatomical ones. The two differ by the constant `T_mano_root_wrist`
(`T_world_wrist = T_world_mano_root @ T_mano_root_wrist` in every frame).
"""


def _frame_doc() -> str:
    return """\
## Frames and units

- `world`: reisom's output frame: object-centred, z up (normal of the support plane), metres.
- `cam`: the camera optical frame (x right, y down, z forward). `obj`: the object mesh's own frame. `scene`: the
  scene reconstructor's frame.
- A transform `T_a_b` (4x4) maps points in frame b to frame a: `p_a = T_a_b @ p_b`.
- SI units: metres, radians, seconds. Quaternions, where a consumer needs them, are (w, x, y, z).
"""


def schema_markdown() -> str:
    """The schema document (markdown) of the npz/json trajectory export."""
    lines = [f"# reisom trajectory export (`{FORMAT}`, version {VERSION})", "",
             "Written by `reisom export npz|json RESULT_DIR --out FILE`: one file with the whole reconstruction in "
             "the world frame. `.npz`: one numpy array per field (strings as 0-d unicode arrays). `.json`: one "
             "object with the same keys, arrays as nested lists (validated by FILE.schema.json). Read either with "
             "`reisom_core.export.read_trajectory(path)`.", "", _frame_doc(), WRIST_FRAME_DOC,
             "## Fields", "", "| field | shape | dtype | frame | unit | meaning |", "|---|---|---|---|---|---|"]
    for f in FIELDS:
        opt = " (optional)" if f.optional else ""
        lines.append(f"| `{f.name}` | {f.shape} | {f.dtype} | {f.frame} | {f.unit} | {f.doc}{opt} |")
    return "\n".join(lines) + "\n"


def _json_type(f: Field) -> dict:
    base = {"float64": {"type": "number"}, "int64": {"type": "integer"}, "bool": {"type": "boolean"},
            "str": {"type": "string"}}[f.dtype]
    dims = [d.strip() for d in f.shape.strip("()").split(",") if d.strip()]
    schema = dict(base)
    for d in reversed(dims):
        schema = {"type": "array", "items": schema}
        if d.isdigit():
            schema["minItems"] = schema["maxItems"] = int(d)
    return schema


def json_schema() -> dict:
    """JSON Schema (draft 2020-12) of the json trajectory export."""
    props = {}
    for f in FIELDS:
        props[f.name] = {**_json_type(f), "description": f"{f.doc} [shape {f.shape}, frame {f.frame}, unit {f.unit}]"}
    props["format"]["const"] = FORMAT
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": f"{FORMAT} v{VERSION}",
            "type": "object", "required": [f.name for f in FIELDS if not f.optional], "properties": props}


def trajectory_arrays(src: ExportSource, with_vertices: bool = False, object_mesh_name: str = "") -> dict:
    """The export's fields as numpy arrays (see FIELDS)."""
    res = src.result
    T = res.num_frames
    joints = src.joints_mano21_world
    T_world_wrist = wrist_pose_from_joints(joints, src.side)
    T_world_root = mano_root_pose(np.asarray(res.hand.hand_pose), joints)
    T_root_wrist = np.asarray(se3.invert_T(T_world_root[0])) @ T_world_wrist[0]
    out = {
        "format": np.array(FORMAT), "version": np.array(VERSION, dtype=np.int64), "sequence": np.array(src.name),
        "stamps_s": np.asarray(res.stamps_s, dtype=np.float64), "frame_index": src.frame_indices,
        "hand_side": np.array(src.side), "hand_model": np.array(res.hand_model),
        "hand_pose": np.asarray(res.hand.hand_pose, dtype=np.float64),
        "betas": np.asarray(res.hand.betas, dtype=np.float64).reshape(10),
        "transl": np.asarray(res.hand.transl, dtype=np.float64),
        "root_joint_rest": (np.full(3, np.nan) if src.root_joint_rest is None
                            else np.asarray(src.root_joint_rest, dtype=np.float64)),
        "joint_names": np.array(MEDIAPIPE_JOINT_NAMES), "joints_world": joints[:, MANO21_TO_MEDIAPIPE],
        "T_world_wrist": T_world_wrist, "T_world_mano_root": T_world_root, "T_mano_root_wrist": T_root_wrist,
        "observed": np.asarray(res.observed, dtype=bool), "frame_valid": src.frame_valid,
        "frame_flags": (np.zeros(T, np.int64) if src.frame_flags is None
                        else np.asarray(src.frame_flags, dtype=np.int64)),
        "stage": np.asarray(res.stage, dtype=np.int64),
        "grasp_frame": np.array(-1 if res.grasp_frame is None else int(res.grasp_frame), dtype=np.int64),
        "T_world_obj": np.asarray(res.T_world_obj, dtype=np.float64), "object_mesh": np.array(object_mesh_name),
        "T_world_cam": np.asarray(res.T_world_cam, dtype=np.float64),
        "T_world_scene": np.asarray(res.T_world_scene, dtype=np.float64),
    }
    if src.intrinsics is not None:
        out["K"] = src.intrinsics.K
        out["image_size"] = np.array([src.intrinsics.width, src.intrinsics.height], dtype=np.int64)
    if with_vertices:
        if src.vertices_world is None or src.hand_faces is None:
            raise InputError("--vertices needs the hand model's vertices, which this source lacks")
        out["vertices_world"] = np.asarray(src.vertices_world, dtype=np.float64)
        out["hand_faces"] = np.asarray(src.hand_faces, dtype=np.int64)
    return out


def _sidecar(path: Path, suffix: str) -> Path:
    return path.with_name(path.stem + suffix)


def export_trajectory(src: ExportSource, out_path: str | Path, fmt: str | None = None, with_vertices: bool = False,
                      mesh_format: str = "ply") -> dict[str, Path]:
    """Write OUT.{npz,json}, the object mesh beside it (OUT.object.{ply,obj}) and OUT.schema.md (+ .schema.json).

    Returns the paths written, keyed "trajectory", "object_mesh", "schema_md", "schema_json".
    """
    out_path = Path(out_path)
    fmt = fmt or out_path.suffix.lstrip(".")
    if fmt not in ("npz", "json"):
        raise InputError(f"trajectory export format must be npz or json, got {fmt!r} ({out_path})")
    written: dict[str, Path] = {}
    mesh_name = ""
    if src.has_object_mesh:
        mesh_path = write_mesh(_sidecar(out_path, f".object.{mesh_format}"), src.object_vertices_obj,
                               src.object_faces, src.object_colors)
        mesh_name = mesh_path.name
        written["object_mesh"] = mesh_path
    arrays = trajectory_arrays(src, with_vertices=with_vertices, object_mesh_name=mesh_name)
    if fmt == "npz":
        written["trajectory"] = atomic_write_npz(out_path, **arrays)
    else:
        doc = {k: (v.item() if v.ndim == 0 else v.tolist()) for k, v in arrays.items()}
        written["trajectory"] = atomic_write_json(out_path, doc)
        written["schema_json"] = atomic_write_json(_sidecar(out_path, ".schema.json"), json_schema())
    written["schema_md"] = atomic_write_text(_sidecar(out_path, ".schema.md"), schema_markdown())
    return written


def read_trajectory(path: str | Path) -> dict[str, np.ndarray]:
    """Read an npz or json trajectory export into numpy arrays with the dtypes of FIELDS."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"trajectory file not found: {path}")
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot read {path}: {exc}") from exc
    elif path.suffix == ".json":
        try:
            raw = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot read {path}: {exc}") from exc
        data = {}
        for k, v in raw.items():
            f = FIELD_BY_NAME.get(k)
            dtype = {"float64": np.float64, "int64": np.int64, "bool": bool, "str": np.str_}[f.dtype] if f else None
            data[k] = np.array(v, dtype=dtype)
    else:
        raise InputError(f"{path}: trajectory files are .npz or .json")
    if str(data.get("format", "")) != FORMAT:
        raise InputError(f"{path} is not a {FORMAT} file (format={data.get('format')!r})")
    missing = [f.name for f in FIELDS if not f.optional and f.name not in data]
    if missing:
        raise InputError(f"{path} lacks fields {missing}")
    return data
