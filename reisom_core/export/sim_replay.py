"""``reisom export sim``: the object's trajectory and mesh for replaying a demonstration in a simulator.

A folder with ``object.obj`` (metres, object frame), ``object_trajectory.npz`` and ``object_trajectory.json`` (the
same arrays) and ``README.md`` describing them. Poses come both as 4x4 ``T_world_obj`` and as ``pose_xyz_wxyz``
(position + unit quaternion w, x, y, z: MuJoCo's ``mocap_pos``/``mocap_quat`` order, Isaac/PyBullet take
x, y, z, w). The hand's wrist pose and fingertips are included as targets for a robot to follow.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reisom_core.errors import InputError
from reisom_core.io.atomic import atomic_write_npz, atomic_write_json, atomic_write_text
from reisom_core.export.mesh_files import write_mesh
from reisom_core.io.export_source import ExportSource
from reisom_core.export.wrist_frame import wrist_pose_from_joints
from reisom_core.geometry import se3
from reisom_core.hand.joints import MANO21_FINGERTIPS

FORMAT = "reisom.sim_replay"
VERSION = 1

README = """\
# reisom simulator replay (`{fmt}`, version {version})

Files:
- `object.obj`: the object mesh, metres, in the object's own frame `obj` (replay it as a free/mocap body).
- `object_trajectory.npz` / `object_trajectory.json`: the same arrays:

| key | shape | meaning |
|---|---|---|
| `stamps_s` | (T,) | frame times, s (`t - stamps_s[0]` is the replay time) |
| `T_world_obj` | (T, 4, 4) | object pose per frame: p_world = T_world_obj @ p_obj |
| `pose_xyz_wxyz` | (T, 7) | the same pose: position (m) + unit quaternion (w, x, y, z), MuJoCo mocap order |
| `T_world_wrist` | (T, 4, 4) | hand wrist frame: origin wrist, z -> middle MCP, x out of the palm, y = z x x |
| `fingertips_world` | (T, 5, 3) | human fingertip positions, thumb..pinky, m |
| `grasp_frame` | () | t*, first frame the object is held (-1: never moves) |
| `stage` | (T,) | 0 approach, 1 interaction |
| `support_plane` | (4,) | table plane a x + b y + c z + d = 0 (world z up, at the object's frame-0 bottom) |
| `gravity` | (3,) | (0, 0, -9.81) m/s^2 in world |

Frames: `world` is reisom's output frame (object-centred, z up = the support plane's normal), metres, seconds.
To replay: load `object.obj` as a body, set its pose to `pose_xyz_wxyz[t]` at time `stamps_s[t] - stamps_s[0]`
(kinematic/mocap body), and drive a robot's wrist to `T_world_wrist` (or the retargeted robot trajectory of
`reisom export retarget`). Frame `t` < `grasp_frame` is the approach: the object rests on the support plane.
"""


def sim_arrays(src: ExportSource) -> dict[str, np.ndarray]:
    res = src.result
    T_world_obj = np.asarray(res.T_world_obj, dtype=np.float64)
    xyz, wxyz = se3.T_to_xyz_wxyz(T_world_obj)
    if src.has_object_mesh:
        z0 = float(np.asarray(se3.transform_points(T_world_obj[0], src.object_vertices_obj))[:, 2].min())
    else:
        z0 = 0.0
    return {
        "format": np.array(FORMAT), "version": np.array(VERSION, dtype=np.int64),
        "stamps_s": np.asarray(res.stamps_s, dtype=np.float64), "T_world_obj": T_world_obj,
        "pose_xyz_wxyz": np.concatenate([np.asarray(xyz), np.asarray(wxyz)], axis=1),
        "T_world_wrist": wrist_pose_from_joints(src.joints_mano21_world, src.side),
        "fingertips_world": src.joints_mano21_world[:, MANO21_FINGERTIPS],
        "grasp_frame": np.array(-1 if res.grasp_frame is None else int(res.grasp_frame), dtype=np.int64),
        "stage": np.asarray(res.stage, dtype=np.int64),
        "support_plane": np.array([0.0, 0.0, 1.0, -z0]), "gravity": np.array([0.0, 0.0, -9.81]),
        "object_mesh": np.array("object.obj"),
    }


def export_sim(src: ExportSource, out_dir: str | Path) -> dict[str, Path]:
    """Write the replay folder; returns the written paths by name."""
    if not src.has_object_mesh:
        raise InputError("sim export needs the object mesh, which the result lacks")
    out_dir = Path(out_dir)
    if out_dir.suffix:
        raise InputError(f"sim export writes a folder: give --out DIR (got {out_dir})")
    arrays = sim_arrays(src)
    written = {"mesh": write_mesh(out_dir / "object.obj", src.object_vertices_obj, src.object_faces),
               "npz": atomic_write_npz(out_dir / "object_trajectory.npz", **arrays),
               "json": atomic_write_json(out_dir / "object_trajectory.json",
                                         {k: (v.item() if v.ndim == 0 else v.tolist()) for k, v in arrays.items()}),
               "readme": atomic_write_text(out_dir / "README.md", README.format(fmt=FORMAT, version=VERSION))}
    return written
