"""One synthetic manipulation sequence end to end: object, scene, camera, ground-truth grasp and motion, rendered
RGB-D frames with masks, and the perception outputs simulated from the preset's error profiles.

``gt.npz`` keys (``save_gt``/``load_gt``; SI units, frames in the names; T frames, V/F object mesh sizes):
  K (3,3), width, height (px), stamps_s (T,), T_world_cam (T,4,4) OpenCV optical frame,
  object_name (str), obj_vertices (V,3) and obj_faces (F,3) in the object frame, obj_vertex_colors (V,3) 0..1,
  T_world_obj (T,4,4), hand_model ("mano"|"open"), side ("right"|"left"), betas (10,), hand_pose (T,48) and
  transl (T,3) MANO parameters in the world frame, joints_world (T,21,3) MANO21 order, visible (T,) bool (at least
  half the hand's vertices project inside the image), hand_occluded (T,) hidden fraction of the hand's pixels,
  grasp_frame (int; the hand touches, the object starts moving after it), stage (T,) 0 grasping / 1 interaction,
  task (str), seed (int), profile (str), config_json (str: the SynthConfig),
  input_hand_pose_cam (T,48), input_transl_cam (T,3), input_betas (10,), input_valid (T,): the simulated
  HaPTIC-like estimate (the "input" / HaPTIC row of the evaluation), camera frame of each frame.
The world frame is the paper's: object-centred (the object's centroid at rest in frame 0), z up.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from jaxtyping import Bool, Float, Int, UInt8
from scipy.spatial.transform import Rotation, Slerp

from reisom_core.determinism import torch_threads
from reisom_core.errors import ConfigError, InputError
from reisom_core.hand import load_hand_model, transform_hand_params
from reisom_core.synth import motion, profiles
from reisom_core.synth.forearm import ForearmConfig, build_forearm, pose_forearm
from reisom_core.synth.grasp import GraspConfig, plan_grasp
from reisom_core.synth.hand_estimates import hand_forward, simulate_hand_estimates
from reisom_core.synth.objects import load_object
from reisom_core.synth.render import Renderer
from reisom_core.synth.scene import PATTERN_SKIN, build_scene, default_intrinsics, moving_camera, static_camera
from reisom_core.types import (STAGE_GRASPING, STAGE_INTERACTION, CameraIntrinsics, ObjectObservations,
                               PerceptionSequence)
from reisom_core.geometry.camera import depth_to_points, in_image, project, voxel_downsample
from reisom_core.io.atomic import atomic_write_npz

ID_OBJECT = 1
ID_HAND = 2
ID_ARM = 3  # the forearm: not the hand (masks, occlusion, scoring), but never static scene either
ID_SCENE = 10
GRASP_DIRECTION_TRIES = 4


@dataclass
class SynthConfig:
    """What to generate. ``frames``/``camera`` default to the profile preset's (dexycb: 52 static, hoi4d: 133
    moving); ``task`` None picks one of motion.TASKS from the seed."""

    object: str = "ycb:006_mustard_bottle"
    frames: int | None = None
    seed: int = 0
    camera: str | None = None  # "static" | "moving"
    profile: str = "dexycb"
    width: int = 640
    height: int = 480
    raw_only: bool = False
    task: str | None = None
    hand_model: str = "auto"  # "auto" | "mano" | "open"
    side: str = "right"
    fps: float = 30.0
    rgb_noise_sigma: float = 2.0  # sensor noise on RGB, 0..255 levels
    forearm: bool = True  # render a forearm attached to the hand (synth/forearm.py; a detector expects an arm)
    grasp: GraspConfig = field(default_factory=GraspConfig)


@dataclass
class GroundTruth:
    """The exact answer of a synthetic sequence (see the module docstring for the gt.npz keys)."""

    intrinsics: CameraIntrinsics
    stamps_s: Float[np.ndarray, "T"]
    T_world_cam: Float[np.ndarray, "T 4 4"]
    object_name: str
    obj_vertices: Float[np.ndarray, "V 3"]
    obj_faces: Int[np.ndarray, "F 3"]
    obj_vertex_colors: Float[np.ndarray, "V 3"]
    T_world_obj: Float[np.ndarray, "T 4 4"]
    hand_model: str
    side: str
    betas: Float[np.ndarray, "10"]
    hand_pose: Float[np.ndarray, "T 48"]
    transl: Float[np.ndarray, "T 3"]
    joints_world: Float[np.ndarray, "T 21 3"]
    visible: Bool[np.ndarray, "T"]
    hand_occluded: Float[np.ndarray, "T"]
    grasp_frame: int
    stage: Int[np.ndarray, "T"]
    task: str
    seed: int
    profile: str
    config_json: str
    input_hand_pose_cam: Float[np.ndarray, "T 48"]
    input_transl_cam: Float[np.ndarray, "T 3"]
    input_betas: Float[np.ndarray, "10"]
    input_valid: Bool[np.ndarray, "T"]

    @property
    def num_frames(self) -> int:
        return int(self.stamps_s.shape[0])


@dataclass
class SynthSequence:
    """Rendered frames, masks, ground truth, the simulated perception and the object prompt (first visible frame)."""

    config: SynthConfig
    rgb: UInt8[np.ndarray, "T H W 3"]
    depth_m: Float[np.ndarray, "T H W"]
    object_mask: Bool[np.ndarray, "T H W"]
    hand_mask: Bool[np.ndarray, "T H W"]
    gt: GroundTruth
    perception: PerceptionSequence
    prompt_frame: int
    prompt_box_xyxy: Float[np.ndarray, "4"]


_STR_KEYS = ("object_name", "hand_model", "side", "task", "profile", "config_json")
_INT_KEYS = ("grasp_frame", "seed")


def save_gt(path: str | Path, gt: GroundTruth) -> Path:
    """Write gt.npz atomically (temp file in the same directory, then os.replace)."""
    arrays: dict[str, np.ndarray] = {"K": gt.intrinsics.K, "width": np.array(gt.intrinsics.width),
                                     "height": np.array(gt.intrinsics.height)}
    for name, value in asdict(gt).items():
        if name == "intrinsics":
            continue
        arrays[name] = np.array(value) if name in _STR_KEYS + _INT_KEYS else np.asarray(value)
    return atomic_write_npz(path, compressed=True, **arrays)


def load_gt(path: str | Path) -> GroundTruth:
    """Read a gt.npz written by ``save_gt``; InputError naming the file when it is missing or incomplete."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"ground truth file not found: {p}")
    try:
        data = np.load(p, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise InputError(f"{p}: not a readable npz file: {exc}") from exc
    names = [f for f in GroundTruth.__dataclass_fields__ if f != "intrinsics"]
    missing = [k for k in names + ["K", "width", "height"] if k not in data.files]
    if missing:
        raise InputError(f"{p}: not a reisom gt.npz, missing keys {missing}")
    kwargs = {}
    for name in names:
        value = data[name]
        if name in _STR_KEYS:
            value = str(value)
        elif name in _INT_KEYS:
            value = int(value)
        kwargs[name] = value
    intr = CameraIntrinsics.from_K(data["K"], int(data["width"]), int(data["height"]))
    return GroundTruth(intrinsics=intr, **kwargs)


def _resolve(config: SynthConfig) -> tuple[profiles.Preset, int, str]:
    pre = profiles.preset(config.profile)
    frames = int(config.frames if config.frames is not None else pre.num_frames)
    camera = config.camera or pre.camera
    if camera not in ("static", "moving"):
        raise ConfigError(f"synth camera must be 'static' or 'moving', got {camera!r}")
    if frames < 12:
        raise ConfigError(f"synth frames must be >= 12, got {frames}")
    if config.width < 32 or config.height < 24:
        raise ConfigError(f"synth image size {config.width}x{config.height} is too small (min 32x24)")
    if config.task is not None and config.task not in motion.TASKS:
        raise ConfigError(f"synth task {config.task!r}: expected one of {motion.TASKS}")
    return pre, frames, camera


def generate_sequence(config: SynthConfig, hand_model=None) -> SynthSequence:
    """Generate one sequence; deterministic for ``config`` (one numpy Generator seeded with ``config.seed``; torch
    runs single-threaded inside so floating-point reductions do not depend on the machine's core count)."""
    with torch_threads(1):
        return _generate(config, hand_model)


HAND_RNG_STREAM = 1  # the second entropy word of the hand estimator's Generator (see hand_rng)
APPEARANCE_RNG_STREAM = 2  # ... of the skin tone and colours' Generator


def hand_rng(seed: int) -> np.random.Generator:
    """The Generator the simulated hand estimator draws from for sequence ``seed`` (independent of the scene's)."""
    return np.random.default_rng([int(seed), HAND_RNG_STREAM])


def with_hand_profile(seq: SynthSequence, profile: str, hand_model=None) -> SynthSequence:
    """The same sequence with the hand estimates of another preset's hand profile (what ``generate_sequence``
    gives for that preset when the presets share the scene settings: frames, camera, field of view, object and
    depth profiles; ConfigError otherwise). The ground truth's input fields and ``profile`` follow."""
    a, b = profiles.preset(seq.gt.profile), profiles.preset(profile)
    if (a.num_frames, a.camera, a.hfov_deg) != (b.num_frames, b.camera, b.hfov_deg) or \
            (a.profile.object_pose, a.profile.object_mesh, a.profile.depth, a.profile.mask) != \
            (b.profile.object_pose, b.profile.object_mesh, b.profile.depth, b.profile.mask):
        raise ConfigError(f"synth presets {a.name!r} and {b.name!r} differ beyond the hand estimator")
    gt = seq.gt
    hand_model = hand_model or load_hand_model(gt.side, kind=gt.hand_model)
    hand_obs, _ = simulate_hand_estimates(hand_rng(gt.seed), hand_model, b.profile.hand, gt.hand_pose, gt.betas,
                                          gt.transl, gt.T_world_cam, gt.intrinsics, gt.visible, gt.hand_occluded,
                                          float(seq.config.fps))
    cfg = json.loads(gt.config_json) if gt.config_json else {}
    cfg["profile"] = b.name
    new_gt = dataclasses.replace(gt, profile=b.name, config_json=json.dumps(cfg, sort_keys=True),
                                 input_hand_pose_cam=hand_obs.hand_pose,
                                 input_transl_cam=hand_obs.transl_cam, input_betas=hand_obs.betas,
                                 input_valid=hand_obs.valid)
    return dataclasses.replace(seq, config=dataclasses.replace(seq.config, profile=b.name), gt=new_gt,
                               perception=dataclasses.replace(seq.perception, hand=hand_obs))


def _generate(config: SynthConfig, hand_model) -> SynthSequence:
    pre, T, camera = _resolve(config)
    rng = np.random.default_rng(config.seed)
    torch.manual_seed(config.seed)
    hand_model = hand_model or load_hand_model(config.side, kind=config.hand_model)
    obj = load_object(config.object)
    task = config.task or str(rng.choice(motion.TASKS))
    timeline = motion.make_timeline(rng, T, config.fps, task)

    # Object at rest: a random yaw about z, origin at its centroid; table plane below it.
    yaw = rng.uniform(0, 2 * math.pi)
    T_world_obj0 = np.eye(4)
    T_world_obj0[:3, :3] = Rotation.from_rotvec([0.0, 0.0, yaw]).as_matrix()
    table_z = -obj.rest_height
    flat = float(np.ptp(obj.vertices[:, 2])) < 0.06
    betas = np.clip(rng.normal(0.0, 0.7, 10), -2.0, 2.0)
    R_obj_world0 = T_world_obj0[:3, :3].T
    # Ground-truth grasp in the object frame; when no verified grasp exists from the sampled direction, the next
    # tries sample another azimuth and alternate between side and top approaches.
    grasp = None
    for attempt in range(GRASP_DIRECTION_TRIES):
        app_az = rng.uniform(0, 2 * math.pi)
        top = flat if attempt % 2 == 0 else not flat
        app_el = rng.uniform(0.9, 1.25) if top else rng.uniform(0.05, 0.5)
        approach_world = np.array([math.cos(app_el) * math.cos(app_az), math.cos(app_el) * math.sin(app_az),
                                   math.sin(app_el)])
        try:
            grasp = plan_grasp(rng, hand_model, obj, R_obj_world0 @ approach_world, betas, table_z, config.grasp)
            break
        except InputError:
            if attempt == GRASP_DIRECTION_TRIES - 1:
                raise
    assert grasp is not None
    approach_world = T_world_obj0[:3, :3] @ grasp.approach_obj
    xy = approach_world[:2]
    approach_xy = xy / np.linalg.norm(xy) if np.linalg.norm(xy) > 1e-3 else np.array([math.cos(app_az),
                                                                                      math.sin(app_az)])
    view_az0 = math.atan2(approach_xy[1], approach_xy[0])
    j_root = hand_model.root_joint(torch.as_tensor(betas, dtype=torch.float32)).numpy().astype(np.float64)

    # Object trajectory and hand trajectory (world).
    scene_keep = [np.zeros(2)]
    T_world_obj = motion.object_task_trajectory(rng, timeline, task, T_world_obj0, np.zeros((0, 2)), approach_xy)
    scene_keep += list(T_world_obj[:, :2, 3][:: max(1, T // 8)])
    hand_pose_w, transl_w = _hand_trajectory(rng, hand_model, grasp, j_root, timeline, T_world_obj,
                                             approach_world, betas)
    verts_w, joints_w = hand_forward(hand_model, hand_pose_w, betas, transl_w)
    scene_keep += list(joints_w[:: max(1, T // 10), 0, :2])

    view_az = view_az0 + rng.choice([-1.0, 1.0]) * rng.uniform(math.radians(60), math.radians(110))
    intr = default_intrinsics(config.width, config.height, pre.hfov_deg)
    if camera == "static":
        cam = static_camera(rng, intr, T, view_az)
    else:
        cam = moving_camera(rng, intr, T_world_obj[:, :3, 3], view_az, config.fps)
    # Clutter stays off the line of sight from the camera to the object (the object is never hidden by it).
    cam_xy = cam.T_world_cam[:, :2, 3].mean(0)
    scene_keep += [f * cam_xy for f in np.linspace(0.0, 1.0, 12)]
    scene = build_scene(rng, table_z, np.array(scene_keep), keep_clear_radius=0.12)
    T_world_cam = cam.T_world_cam

    # Render.
    H, W = config.height, config.width
    rgb = np.zeros((T, H, W, 3), np.uint8)
    depth = np.zeros((T, H, W), np.float32)
    obj_mask = np.zeros((T, H, W), bool)
    hand_mask = np.zeros((T, H, W), bool)
    arm_mask = np.zeros((T, H, W), bool)
    hand_occ = np.zeros(T)
    obj_occ = np.zeros(T)
    with torch.no_grad():
        all_closed, closed_f = hand_model.closed_mesh(torch.as_tensor(verts_w, dtype=torch.float32))
    all_closed, closed_f = all_closed.numpy(), closed_f.numpy()
    # appearance draws from its own stream (the scene's stream is consumed exactly as before the skin had tones)
    look = np.random.default_rng([int(config.seed), APPEARANCE_RNG_STREAM])
    tone = skin_tone(look)
    skin = skin_colors(rng.random((all_closed.shape[1], 1)), look, tone)
    arm_v = None
    if config.forearm:
        arm = build_forearm(hand_model, betas, ForearmConfig())
        arm_v = pose_forearm(arm, hand_pose_w, transl_w)
    with Renderer(intr) as renderer:
        for i, m in enumerate(scene.meshes):
            renderer.set_mesh(m.name, m.vertices, m.faces, m.colors, ID_SCENE + i, m.pattern)
        renderer.set_mesh("object", obj.vertices, obj.faces, obj.vertex_colors, ID_OBJECT)
        renderer.set_mesh("hand", all_closed[0], closed_f, skin, ID_HAND, PATTERN_SKIN,
                          _vertex_normals(all_closed[0], closed_f))
        if arm_v is not None:
            renderer.set_mesh("forearm", arm_v[0], arm.faces, skin_colors(look.random((arm_v.shape[1], 1)), look,
                                                                          tone), ID_ARM, PATTERN_SKIN)
        for t in range(T):
            renderer.update_vertices("hand", all_closed[t], _vertex_normals(all_closed[t], closed_f))
            if arm_v is not None:
                renderer.update_vertices("forearm", arm_v[t], _vertex_normals(arm_v[t], arm.faces))
            poses = {"object": T_world_obj[t]}
            out = renderer.render(T_world_cam[t], poses)
            noise = rng.normal(0.0, config.rgb_noise_sigma, out.rgb.shape) if config.rgb_noise_sigma > 0 else 0.0
            rgb[t] = np.clip(out.rgb.astype(np.float64) + noise, 0, 255).round().astype(np.uint8)
            depth[t] = out.depth_m
            obj_mask[t] = out.ids == ID_OBJECT
            hand_mask[t] = out.ids == ID_HAND
            arm_mask[t] = out.ids == ID_ARM
            hand_alone = int((renderer.render(T_world_cam[t], poses, only=["hand"]).ids == ID_HAND).sum())
            obj_alone = int((renderer.render(T_world_cam[t], poses, only=["object"]).ids == ID_OBJECT).sum())
            hand_occ[t] = 1.0 - hand_mask[t].sum() / hand_alone if hand_alone else 1.0
            obj_occ[t] = 1.0 - obj_mask[t].sum() / obj_alone if obj_alone else 1.0

    visible = hand_visibility(verts_w, T_world_cam, intr)
    stage = np.where(np.arange(T) <= timeline.grasp_frame, STAGE_GRASPING, STAGE_INTERACTION).astype(np.int64)

    # Simulated perception.
    prof = pre.profile
    # the hand estimator's errors draw from their own stream: the same seed gives the same scene, object track and
    # camera under every preset that shares the scene settings (e.g. dexycb and dexycb-mild), only the hand differs
    hand_obs, _ = simulate_hand_estimates(hand_rng(config.seed), hand_model, prof.hand, hand_pose_w, betas, transl_w,
                                          T_world_cam, intr, visible, hand_occ, config.fps)
    k = profiles.sample_depth_scale(rng, prof.depth)
    T_scene_cam = profiles.simulate_camera_poses(rng, T_world_cam, k, camera == "moving", prof.depth)
    T_cam_obj = np.linalg.inv(T_world_cam) @ T_world_obj
    obj_in_view = obj_mask.reshape(T, -1).sum(1) > 0
    T_cam_obj_est, obj_valid = profiles.simulate_object_poses(rng, T_cam_obj, k, obj_occ, obj_in_view,
                                                              prof.object_pose)
    mesh_v, mesh_f, mesh_c, _ = profiles.simulate_object_mesh(rng, obj.vertices, obj.faces, obj.vertex_colors, k,
                                                              prof.object_mesh)
    masks_est = profiles.simulate_masks(rng, obj_mask, prof.mask)
    cloud, cloud_c = _scene_cloud(rng, depth, rgb, hand_mask | arm_mask, T_scene_cam, intr, k, prof.depth)
    perception = PerceptionSequence(
        stamps_s=timeline.stamps_s, intrinsics=intr, T_scene_cam=T_scene_cam, hand=hand_obs,
        obj=ObjectObservations(vertices_obj=mesh_v, faces=mesh_f, T_cam_obj=T_cam_obj_est, valid=obj_valid,
                               object_id=obj.name, vertex_colors=mesh_c, source="synth:image-to-3d+foundationpose"),
        scene_points=cloud, scene_colors=cloud_c, masks=masks_est, name=f"synth_{obj.name}_{config.seed}")

    cfg = asdict(config)
    gt = GroundTruth(
        intrinsics=intr, stamps_s=timeline.stamps_s, T_world_cam=T_world_cam, object_name=obj.name,
        obj_vertices=np.array(obj.vertices), obj_faces=np.array(obj.faces),
        obj_vertex_colors=np.array(obj.vertex_colors), T_world_obj=T_world_obj, hand_model=hand_model.name,
        side=hand_model.side, betas=betas, hand_pose=hand_pose_w, transl=transl_w, joints_world=joints_w,
        visible=visible, hand_occluded=hand_occ, grasp_frame=int(timeline.grasp_frame), stage=stage, task=task,
        seed=int(config.seed), profile=pre.name, config_json=json.dumps(cfg, sort_keys=True),
        input_hand_pose_cam=hand_obs.hand_pose, input_transl_cam=hand_obs.transl_cam, input_betas=hand_obs.betas,
        input_valid=hand_obs.valid)
    prompt_frame = int(np.argmax(obj_in_view)) if obj_in_view.any() else 0
    vv, uu = np.nonzero(obj_mask[prompt_frame])
    if len(uu) == 0:
        raise InputError(f"synthetic sequence seed {config.seed}: object {obj.name} covers no pixel in any frame "
                         f"at {config.width}x{config.height} (too small an image, or hidden): use a larger --size")
    box = np.array([uu.min(), vv.min(), uu.max() + 1, vv.max() + 1], np.float64)
    return SynthSequence(config=config, rgb=rgb, depth_m=depth, object_mask=obj_mask, hand_mask=hand_mask, gt=gt,
                         perception=perception, prompt_frame=prompt_frame, prompt_box_xyxy=box)


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit area-weighted vertex normals (smooth shading of the skin)."""
    import trimesh

    return np.asarray(trimesh.Trimesh(vertices, faces, process=False).vertex_normals)


def skin_tone(rng: np.random.Generator) -> np.ndarray:
    """One person's skin albedo (linear RGB 0..1): hue, saturation and value drawn over light to medium-dark
    tones (the range of the people in hand datasets such as DexYCB)."""
    import colorsys

    return np.array(colorsys.hsv_to_rgb(rng.uniform(0.025, 0.075), rng.uniform(0.28, 0.5), rng.uniform(0.5, 0.92)))


def skin_colors(u: np.ndarray, rng: np.random.Generator, tone: np.ndarray) -> np.ndarray:
    """Per-vertex skin colours (n, 3): ``tone`` with a little per-vertex variation in brightness (from the uniform
    draws ``u`` (n, 1)) and in redness."""
    c = tone[None] * (0.93 + 0.14 * u)
    c[:, 0] *= 1.0 + 0.05 * rng.standard_normal(len(u))
    return np.clip(c, 0.0, 1.0)


def hand_visibility(vertices_world: Float[np.ndarray, "T V 3"], T_world_cam: Float[np.ndarray, "T 4 4"],
                    intrinsics: CameraIntrinsics, min_fraction: float = 0.5) -> Bool[np.ndarray, "T"]:
    """True where at least ``min_fraction`` of the hand's vertices project inside the image, in front."""
    T_cam_world = np.linalg.inv(T_world_cam)
    p = np.einsum("tij,tvj->tvi", T_cam_world[:, :3, :3], vertices_world) + T_cam_world[:, None, :3, 3]
    uv, z = project(p, intrinsics)
    return np.asarray(in_image(np.asarray(uv), np.asarray(z), intrinsics)).mean(1) >= min_fraction


def _hand_trajectory(rng, hand_model, grasp, j_root, timeline: motion.Timeline, T_world_obj, approach_world, betas):
    """World MANO params per frame: approach (fingers closing) -> rigid with the object -> optional release."""
    T = timeline.num_frames
    g = timeline.grasp_frame
    pose_g, transl_g = transform_hand_params(grasp.hand_pose_obj[None], grasp.transl_obj[None], j_root,
                                             T_world_obj[g])
    pose_open, _ = transform_hand_params(grasp.open_hand_pose_obj[None], grasp.transl_obj[None], j_root,
                                         T_world_obj[g])
    root_g = transl_g[0] + j_root
    d = np.asarray(approach_world, float)
    pregrasp = root_g + 0.07 * d + np.array([0.0, 0.0, 0.02])
    start = root_g + 0.6 * d + np.array([0.0, 0.0, 0.12])
    path, close = motion.hand_path(timeline, start, pregrasp, root_g)
    # Global orientation: from a rotated carrying pose to the grasp orientation.
    R_g = Rotation.from_rotvec(pose_g[0, :3])
    tilt = Rotation.from_rotvec(rng.normal(0.0, 1.0, 3) / math.sqrt(3) * rng.uniform(0.2, 0.5))
    slerp = Slerp([0.0, 1.0], Rotation.concatenate([tilt * R_g, R_g]))
    hand_pose = np.zeros((T, 48))
    transl = np.zeros((T, 3))
    for t in range(g + 1):
        s = float(motion.min_jerk(np.array(t / max(timeline.pregrasp_frame, 1))))
        hand_pose[t, :3] = slerp([s]).as_rotvec()[0]
        hand_pose[t, 3:] = pose_open[0, 3:] + close[t] * (pose_g[0, 3:] - pose_open[0, 3:])
        transl[t] = path[t] - j_root
    hand_pose[g] = pose_g[0]
    transl[g] = transl_g[0]
    end = timeline.manip_end
    n_rigid = end - g
    if n_rigid > 0:
        p, tr = transform_hand_params(np.repeat(grasp.hand_pose_obj[None], n_rigid, 0),
                                      np.repeat(grasp.transl_obj[None], n_rigid, 0), j_root,
                                      T_world_obj[g + 1:end + 1])
        hand_pose[g + 1:end + 1], transl[g + 1:end + 1] = p, tr
    if timeline.release and end < T - 1:
        root_end = transl[end] + j_root
        away = d.copy()
        away[2] = max(away[2], 0.3)
        away /= np.linalg.norm(away)
        rpath, rclose = motion.retreat_path(timeline, root_end, away)
        p_open_end, _ = transform_hand_params(grasp.open_hand_pose_obj[None], grasp.transl_obj[None], j_root,
                                              T_world_obj[end])
        for k in range(len(rpath)):
            t = end + 1 + k
            hand_pose[t, :3] = hand_pose[end, :3]
            hand_pose[t, 3:] = p_open_end[0, 3:] + rclose[k] * (hand_pose[end, 3:] - p_open_end[0, 3:])
            transl[t] = rpath[k] - j_root
    return hand_pose, transl


def _scene_cloud(rng, depth, rgb, hand_mask, T_scene_cam, intr, k, prof: profiles.DepthProfile):
    """SpatialTrackerV2-like cloud: noisy scaled depth of keyframes (every ``cloud_keyframe_every`` frames), hand
    pixels removed, fused in the scene frame and voxel-downsampled."""
    frames = list(range(0, len(depth), max(1, prof.cloud_keyframe_every)))
    noisy = profiles.simulate_depth(rng, depth[frames], k, prof)
    pts, cols = [], []
    for i, t in enumerate(frames):
        p, _, c = depth_to_points(noisy[i], intr, T_scene_cam[t], mask=~hand_mask[t], colors=rgb[t])
        pts.append(p)
        cols.append(c)
    points, colors = voxel_downsample(np.concatenate(pts), prof.cloud_voxel_m, np.concatenate(cols))
    return points.astype(np.float32), colors.astype(np.float32)
