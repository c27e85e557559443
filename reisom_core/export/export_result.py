"""``reisom export FORMAT RESULT_DIR --out PATH``: one entry point per output format, over a result directory."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reisom_core.errors import InputError
from reisom_core.export.validity import apply_invalid_frames, check_quality
from reisom_core.io.export_source import ExportSource, load_export_source
from reisom_core.export.wrist_frame import wrist_pose_from_joints
from reisom_core.hand.joints import MANO16_JOINT_NAMES, MANO21_TO_MEDIAPIPE
from reisom_core.export.lerobot_dataset import LeRobotEpisode, write_lerobot_dataset
from reisom_core.export.retarget import retarget_keypoints
from reisom_core.export.robots import check_robot_side, named_robot, urdf_robot
from reisom_core.export.sim_replay import export_sim
from reisom_core.geometry import so3
from reisom_core.viz.input_frames import read_input_frames
from reisom_core.viz.video import even_size

log = logging.getLogger(__name__)
FORMATS = ("npz", "json", "retarget", "lerobot", "sim")


@dataclass
class ExportOptions:
    """Options of ``reisom export`` (each applies to the formats named in its comment)."""

    vertices: bool = False  # npz/json: include the hand mesh vertices per frame
    mesh_format: str = "ply"  # npz/json: the object mesh file written beside the export (ply or obj)
    robot: str | None = None  # retarget/lerobot: a named robot (allegro, leap, ability, inspire, schunk)
    urdf: str | None = None  # retarget/lerobot: any hand URDF instead of a named robot
    robot_dirs: list[str] = field(default_factory=list)  # where named robots' URDFs are searched first
    wrist_link: str | None = None  # --urdf: the link whose pose is exported (default: the URDF root)
    tip_links: list[str] | None = None  # --urdf: fingertip links, thumb first (default: found by heuristics)
    scale: float | str = 1.0  # retarget: human keypoints scaled about the wrist (float or "auto")
    bag: str | None = None  # lerobot: the input bag with the camera frames (default RESULT_DIR/result.mcap)
    task: str = ""  # lerobot: the task description
    camera: str = "camera"  # lerobot: observation.images.<camera>
    overwrite: bool = False  # lerobot: replace an existing dataset folder
    invalid_frames: str = "refuse"  # frames that failed the quality checks: refuse, cut (longest valid run), keep
    accept_poor: bool = False  # export a result below its quality gates
    robot_side: str | None = None  # --urdf: the robot hand's side when its geometry and name cannot tell


@dataclass
class ExportReport:
    """What an export wrote, and lines to print (the last one is the headline figure)."""

    paths: dict[str, Path]
    lines: list[str]
    values: dict[str, float] = field(default_factory=dict)


def _robot(options: ExportOptions, side: str):
    if bool(options.robot) == bool(options.urdf):
        raise InputError("give exactly one of --robot NAME or --urdf PATH")
    if options.robot:
        robot = named_robot(options.robot, side=side, robot_dirs=options.robot_dirs)
    else:
        robot = urdf_robot(options.urdf, tip_links=options.tip_links, wrist_link=options.wrist_link)
    robot.side = check_robot_side(robot, side, options.robot_side)
    return robot


def retarget_source(src: ExportSource, options: ExportOptions):
    keypoints = src.joints_mano21_world[:, MANO21_TO_MEDIAPIPE]
    return retarget_keypoints(keypoints, _robot(options, src.side), scale=options.scale)


def _rotvec(R: np.ndarray) -> np.ndarray:
    return np.asarray(so3.matrix_to_axis_angle(R))


def hand_state(src: ExportSource) -> tuple[np.ndarray, list[str]]:
    """Per-frame hand state: wrist position (3), wrist rotation vector (3) of T_world_wrist, 15 MANO finger
    joints as axis-angle (45)."""
    T = wrist_pose_from_joints(src.joints_mano21_world, src.side)
    fingers = np.asarray(src.result.hand.hand_pose, dtype=np.float64)[:, 3:]
    names = ["wrist_x", "wrist_y", "wrist_z", "wrist_rx", "wrist_ry", "wrist_rz"]
    names += [f"{j}_{a}" for j in MANO16_JOINT_NAMES[1:] for a in ("rx", "ry", "rz")]
    return np.concatenate([T[:, :3, 3], _rotvec(T[:, :3, :3]), fingers], axis=1), names


def robot_state(rt) -> tuple[np.ndarray, list[str]]:
    """Per-frame robot state: wrist link position (3), rotation vector (3), joint positions."""
    T = rt.T_world_robot_wrist
    names = ["wrist_x", "wrist_y", "wrist_z", "wrist_rx", "wrist_ry", "wrist_rz"] + list(rt.joint_names)
    return np.concatenate([T[:, :3, 3], _rotvec(T[:, :3, :3]), rt.qpos], axis=1), names


def lerobot_episode(src: ExportSource, options: ExportOptions, task: str | None = None):
    """The LeRobot episode of one result: observation.state = the state at t, action = the state at t+1 (absolute
    target; the last frame repeats), video = the input camera frames; plus lines for the report."""
    res = src.result
    task = task or options.task
    if not task:
        raise InputError("lerobot export needs --task 'what the demonstration does'")
    bag = Path(options.bag) if options.bag else (src.result_dir / "result.mcap" if src.result_dir else None)
    if bag is None or not bag.is_file():
        raise InputError(f"lerobot export needs the camera frames: give --bag INPUT.mcap (tried {bag})")
    frames = read_input_frames(bag, res.stamps_s, with_depth=False)
    missing = [t for t, f in enumerate(frames.rgb) if f is None]
    if missing:
        raise InputError(f"{bag} has no RGB image for result frames {missing[:10]}{'...' if len(missing) > 10 else ''}")
    lines = []
    if options.robot or options.urdf:
        rt = retarget_source(src, options)
        state, names = robot_state(rt)
        robot_type = rt.robot
        lines.append(f"robot {rt.robot}: mean fingertip error {1000 * rt.mean_fingertip_error_m:.1f} mm")
    else:
        state, names = hand_state(src)
        robot_type = f"human_{src.side}_hand_{res.hand_model}"
    action = np.concatenate([state[1:], state[-1:]], axis=0)
    dt = float(np.median(np.diff(res.stamps_s))) if res.num_frames > 1 else 1 / 30
    fps = max(1, int(round(1.0 / dt)))
    if np.max(np.abs(np.diff(res.stamps_s) - 1.0 / fps)) > 0.5 / fps:
        log.warning("lerobot: input stamps are irregular; LeRobot timestamps are frame_index / %d fps", fps)
    video = np.stack([even_size(f) for f in frames.rgb])
    episode = LeRobotEpisode(state=state, action=action, state_names=names, action_names=names, frames=video,
                             fps=fps, task=task, camera=options.camera, robot_type=robot_type)
    return episode, lines


def export_lerobot(src: ExportSource, out: Path, options: ExportOptions) -> ExportReport:
    """A LeRobot v3.0 dataset of one episode (see ``lerobot_episode``)."""
    episode, lines = lerobot_episode(src, options)
    root = write_lerobot_dataset(out, episode, overwrite=options.overwrite)
    video = episode.frames
    lines.append(f"LeRobot v3.0 dataset {root}: {src.result.num_frames} frames at {episode.fps} fps, state/action "
                 f"{episode.state.shape[1]}, video observation.images.{options.camera} {video.shape[2]}x"
                 f"{video.shape[1]}")
    return ExportReport({"dataset": root}, lines)


def export_result(fmt: str, result_dir: str | Path, out: str | Path, options: ExportOptions | None = None,
                  hand_model=None) -> ExportReport:
    """Run one export of a result directory; see ``FORMATS``."""
    options = options or ExportOptions()
    out = Path(out)
    if fmt not in FORMATS:
        raise InputError(f"unknown export format {fmt!r}; choose one of {', '.join(FORMATS)}")
    src = load_export_source(result_dir, with_vertices=fmt in ("npz", "json") and options.vertices,
                             hand_model=hand_model)
    notes = check_quality(src, options.accept_poor)
    src, cut = apply_invalid_frames(src, options.invalid_frames)
    report = _export(fmt, src, out, options)
    report.lines[:0] = notes + cut
    return report


def _export(fmt: str, src: ExportSource, out: Path, options: ExportOptions) -> ExportReport:
    if fmt in ("npz", "json"):
        from reisom_core.export.trajectory_file import export_trajectory

        if out.suffix != f".{fmt}":
            out = out.with_name(out.name + f".{fmt}")
        paths = export_trajectory(src, out, fmt=fmt, with_vertices=options.vertices, mesh_format=options.mesh_format)
        return ExportReport(paths, [f"wrote {p}" for p in paths.values()])
    if fmt == "retarget":
        from reisom_core.export.retarget import save_retarget_npz

        if out.suffix != ".npz":
            out = out.with_name(out.name + ".npz")
        rt = retarget_source(src, options)
        path = save_retarget_npz(out, rt, stamps_s=src.result.stamps_s, observed=src.result.observed,
                                 frame_index=src.frame_indices, frame_valid=src.frame_valid)
        lim = rt.joint_limits
        inside = bool(np.all((rt.qpos >= lim[:, 0]) & (rt.qpos <= lim[:, 1])))
        mean_mm = 1000 * rt.mean_fingertip_error_m
        lines = [f"wrote {path}",
                 f"robot {rt.robot} ({rt.urdf_path}): {len(rt.joint_names)} joints, {src.num_frames} frames, "
                 f"{1000 * rt.seconds_per_frame:.1f} ms/frame, scale {rt.scale:.3f}, joint limits respected: {inside}",
                 "fingertip error per finger (mm): " + ", ".join(
                     f"{t}={1000 * e:.1f}" for t, e in zip(rt.tip_links, rt.fingertip_error_m.mean(0))),
                 f"mean fingertip error: {mean_mm:.2f} mm"]
        return ExportReport({"retarget": path}, lines, {"mean_fingertip_error_mm": mean_mm})
    if fmt == "lerobot":
        return export_lerobot(src, out, options)

    paths = export_sim(src, out)
    return ExportReport(paths, [f"wrote {p}" for p in paths.values()])
