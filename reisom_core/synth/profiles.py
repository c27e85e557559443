"""Perception error profiles: documented dataclasses that turn ground truth into outputs shaped like each
foundation model's known behaviour (HaPTIC hands, FoundationPose object poses, image-to-3D meshes,
SpatialTrackerV2 depth and camera poses, SAM2 masks), and the two dataset presets ``dexycb`` and ``hoi4d``.

Every function draws from the ``numpy.random.Generator`` it is given (one per sequence), never from global state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from jaxtyping import Bool, Float, Int
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from reisom_core.errors import ConfigError


@dataclass
class HandEstimateProfile:
    """HaPTIC-like per-frame hand estimates in the camera frame.

    The 2D reprojection is accurate, the distance along the viewing ray is not: the hand is moved rigidly so that
    its root joint r_cam becomes s(t) r_cam (scaling about the camera centre keeps the root's pixel), with
    s(t) = s0 exp(w(t)) (1 + j(t)); s0 - 1 ~ N(0, depth_scale_sigma) per sequence, w a random walk with
    depth_drift_sigma_per_sqrt_s smoothed over drift_smoothing_frames, j a smoothed per-frame jitter. The articulated pose gets temporally smooth
    joint-angle noise whose magnitude is calibrated per sequence so that the root-aligned MPJPE over the visible
    frames equals ``root_aligned_mpjpe_mm`` (the paper's HaPTIC: 7.88 mm DexYCB, 19.15 mm HOI4D). Frames where the
    hand is out of view, mostly occluded, or randomly dropped are missed (valid = False).
    """

    depth_scale_sigma: float = 0.10
    depth_drift_sigma_per_sqrt_s: float = 0.15
    drift_smoothing_frames: float = 8.0  # the drift is a smoothed random walk (no frame-to-frame jumps)
    depth_jitter_sigma: float = 0.01
    root_aligned_mpjpe_mm: float = 8.0
    global_orient_to_finger_ratio: float = 0.5  # global-orientation noise std relative to the finger noise std
    noise_smoothing_frames: float = 4.0  # std of the Gaussian temporal filter of all noise (HaPTIC is smooth)
    betas_sigma: float = 0.3
    occluded_miss_fraction: float = 0.7  # missed when more than this fraction of the hand's pixels is hidden
    miss_probability: float = 0.02  # per-frame chance of a dropped detection run starting
    miss_run_frames: tuple[int, int] = (1, 4)
    min_scale: float = 0.6
    max_scale: float = 1.6
    # entry transient: where the hand enters the view (truncated at the border, small, blurred) a monocular
    # estimator's depth is worst; s(t) gets the factor exp(e exp(-(t - t_first) / entry_decay_frames)), e ~
    # N(0, entry_depth_sigma), t_first the first frame the hand is visible. MRPE aligns that frame, so its error
    # shifts the whole trajectory (what a real view showed, shared/notes/real-data.md). 0 = none.
    entry_depth_sigma: float = 0.0
    entry_decay_frames: float = 8.0


@dataclass
class ObjectPoseProfile:
    """FoundationPose-like object poses T_cam_obj: mm/degree jitter (worse along the optical axis) and occasional
    loss of track (valid = False), always when the object is mostly occluded or leaves the image."""

    trans_sigma_m: float = 0.002  # x, y in the camera frame
    depth_sigma_m: float = 0.004  # along the optical axis
    rot_sigma_rad: float = math.radians(1.0)
    noise_smoothing_frames: float = 2.0  # tracking: the error is correlated over a few frames
    loss_probability: float = 0.01  # per-frame chance of a lost-track run starting
    loss_run_frames: tuple[int, int] = (1, 5)
    occluded_loss_fraction: float = 0.8


@dataclass
class ObjectMeshProfile:
    """Image-to-3D-like (Hi3DGen/Amodal3R + depth-based scale recovery) object mesh: a scale error about the
    centroid and lost detail from volume-preserving Laplacian smoothing."""

    scale_sigma: float = 0.04
    smoothing_iterations: int = 8
    smoothing_lambda: float = 0.5
    color_jitter: float = 0.05


@dataclass
class DepthProfile:
    """SpatialTrackerV2-like video depth and camera poses in the scene frame (= the first camera frame): one global
    scale error k for depth, camera translations, object translations and the recovered mesh scale, smooth
    per-pixel noise, and a small random-walk drift of the camera poses."""

    scale_sigma: float = 0.03
    noise_sigma_frac: float = 0.006
    cam_trans_walk_sigma_m: float = 0.0005  # per frame, moving camera only
    cam_rot_walk_sigma_rad: float = math.radians(0.05)  # per frame, moving camera only
    static_cam_jitter_m: float = 0.0003
    cloud_voxel_m: float = 0.006
    cloud_keyframe_every: int = 30


@dataclass
class MaskProfile:
    """SAM2-like object masks: the true mask eroded or dilated by a random radius and shifted by up to a pixel."""

    max_boundary_px: int = 2
    max_shift_px: int = 1


@dataclass
class PerceptionProfile:
    """All simulated perception stages of one preset."""

    hand: HandEstimateProfile = field(default_factory=HandEstimateProfile)
    object_pose: ObjectPoseProfile = field(default_factory=ObjectPoseProfile)
    object_mesh: ObjectMeshProfile = field(default_factory=ObjectMeshProfile)
    depth: DepthProfile = field(default_factory=DepthProfile)
    mask: MaskProfile = field(default_factory=MaskProfile)


@dataclass
class Preset:
    """A dataset-like preset: sequence length, camera kind, field of view and perception profile."""

    name: str
    num_frames: int
    camera: str  # "static" | "moving"
    hfov_deg: float
    profile: PerceptionProfile


# The hand estimator's errors of the paper-calibrated presets (docs/synth-calibration.md): the depth along the
# viewing ray drifts slowly and widely (a monocular estimator's scale ambiguity), so that over the standard suite
# the input MRPE matches the paper's HaPTIC rows (DexYCB 150.72 mm, HOI4D 137.63 mm) while the root-aligned
# MPJPE (7.88 / 19.15 mm) and the jerk stay HaPTIC's. The -mild presets keep the earlier, milder errors.
PAPER_HAND = {
    "dexycb": dict(root_aligned_mpjpe_mm=7.88, depth_scale_sigma=0.10, depth_drift_sigma_per_sqrt_s=0.556,
                   drift_smoothing_frames=20.0, depth_jitter_sigma=0.01, entry_depth_sigma=0.444,
                   entry_decay_frames=8.0, miss_probability=0.02, min_scale=0.5, max_scale=2.0),
    "hoi4d": dict(root_aligned_mpjpe_mm=19.15, depth_scale_sigma=0.10, depth_drift_sigma_per_sqrt_s=0.408,
                  drift_smoothing_frames=20.0, depth_jitter_sigma=0.01, entry_depth_sigma=0.326,
                  entry_decay_frames=8.0, miss_probability=0.03, min_scale=0.5, max_scale=2.0),
}
MILD_HAND = {
    "dexycb": dict(root_aligned_mpjpe_mm=8.0),
    "hoi4d": dict(root_aligned_mpjpe_mm=19.0, depth_scale_sigma=0.10, depth_drift_sigma_per_sqrt_s=0.12,
                  miss_probability=0.03),
}


def preset(name: str) -> Preset:
    """``dexycb``: static third-person camera, 52 frames, HaPTIC 7.88 mm; ``hoi4d``: head-mounted moving camera,
    133 frames, HaPTIC 19.15 mm, more pose jitter (the paper's averages 52.11 / 133.52 frames). Their hand errors
    are calibrated to the paper's input rows (PAPER_HAND); ``dexycb-mild`` / ``hoi4d-mild`` are the same scenes
    with milder hand errors (MILD_HAND: a good estimator)."""
    base, _, variant = name.partition("-")
    if variant not in ("", "mild") or base not in ("dexycb", "hoi4d"):
        raise ConfigError(f"unknown synth profile {name!r}; expected one of {', '.join(PRESETS)}")
    hand = HandEstimateProfile(**(MILD_HAND if variant else PAPER_HAND)[base])
    if base == "dexycb":
        return Preset(name, 52, "static", 55.0, PerceptionProfile(hand=hand))
    prof = PerceptionProfile(
        hand=hand,
        object_pose=ObjectPoseProfile(trans_sigma_m=0.0025, depth_sigma_m=0.005, rot_sigma_rad=math.radians(1.5)),
        depth=DepthProfile(scale_sigma=0.04, noise_sigma_frac=0.008))
    return Preset(name, 133, "moving", 65.0, prof)


PRESETS = ("dexycb", "hoi4d", "dexycb-mild", "hoi4d-mild")


# --------------------------------------------------------------------------------------------------------------
# Noise primitives


def smooth_noise(rng: np.random.Generator, shape: tuple[int, ...], sigma: float, smoothing_frames: float
                 ) -> np.ndarray:
    """Gaussian noise along axis 0 filtered by a Gaussian of std ``smoothing_frames``, rescaled to std ``sigma``."""
    white = rng.standard_normal(shape)
    if smoothing_frames <= 0 or shape[0] < 2:
        return sigma * white
    smoothed = gaussian_filter1d(white, smoothing_frames, axis=0, mode="nearest")
    delta = np.zeros(4 * int(math.ceil(4 * smoothing_frames)) + 1)
    delta[len(delta) // 2] = 1.0
    gain = float(np.linalg.norm(gaussian_filter1d(delta, smoothing_frames, mode="constant")))
    return sigma * smoothed / gain


def dropout_runs(rng: np.random.Generator, num_frames: int, start_probability: float, run_frames: tuple[int, int]
                 ) -> Bool[np.ndarray, "T"]:
    """True on frames inside randomly started runs of length in ``run_frames`` (inclusive)."""
    out = np.zeros(num_frames, bool)
    starts = rng.random(num_frames) < start_probability
    lengths = rng.integers(run_frames[0], run_frames[1] + 1, size=num_frames)
    for i in np.nonzero(starts)[0]:
        out[i:i + lengths[i]] = True
    return out


def perturb_rotations(rng: np.random.Generator, R: Float[np.ndarray, "T 3 3"], sigma_rad: float,
                      smoothing_frames: float) -> Float[np.ndarray, "T 3 3"]:
    """Left-multiply rotations by small random rotations (axis-angle noise, std ``sigma_rad`` per axis)."""
    noise = smooth_noise(rng, (len(R), 3), sigma_rad, smoothing_frames)
    return Rotation.from_rotvec(noise).as_matrix() @ R


# --------------------------------------------------------------------------------------------------------------
# Stage simulators (array level; sequence.py wires them to the hand model and renderer)


def sample_depth_scale(rng: np.random.Generator, profile: DepthProfile) -> float:
    """The global scale error k of the scene reconstruction (1 = metric)."""
    return float(np.clip(1.0 + rng.normal(0.0, profile.scale_sigma), 0.8, 1.25))


def simulate_depth(rng: np.random.Generator, depth_m: Float[np.ndarray, "T H W"], scale: float,
                   profile: DepthProfile) -> Float[np.ndarray, "T H W"]:
    """Video depth: k * depth * (1 + smooth noise); 0 (no depth) stays 0."""
    import cv2

    out = np.empty_like(depth_m, dtype=np.float32)
    for t in range(len(depth_m)):
        n = rng.standard_normal(depth_m.shape[1:]).astype(np.float32)
        n = cv2.GaussianBlur(n, (0, 0), 1.5)
        n *= profile.noise_sigma_frac / max(float(n.std()), 1e-9)
        out[t] = depth_m[t] * scale * (1.0 + n)
    out[depth_m <= 0] = 0.0
    return out


def simulate_camera_poses(rng: np.random.Generator, T_world_cam: Float[np.ndarray, "T 4 4"], scale: float,
                          moving: bool, profile: DepthProfile) -> Float[np.ndarray, "T 4 4"]:
    """Estimated T_scene_cam with scene = first camera frame: scaled translations plus drift; frame 0 = I."""
    T_scene_cam = np.linalg.inv(T_world_cam[0]) @ T_world_cam
    out = T_scene_cam.copy()
    out[:, :3, 3] *= scale
    T = len(T_world_cam)
    if moving:
        walk_t = np.cumsum(rng.normal(0.0, profile.cam_trans_walk_sigma_m, (T, 3)), axis=0)
        walk_r = np.cumsum(rng.normal(0.0, profile.cam_rot_walk_sigma_rad, (T, 3)), axis=0)
    else:
        walk_t = rng.normal(0.0, profile.static_cam_jitter_m, (T, 3))
        walk_r = np.zeros((T, 3))
    walk_t[0] = 0.0
    walk_r[0] = 0.0
    out[:, :3, :3] = Rotation.from_rotvec(walk_r).as_matrix() @ out[:, :3, :3]
    out[:, :3, 3] += walk_t
    out[0] = np.eye(4)
    return out


def simulate_object_poses(rng: np.random.Generator, T_cam_obj: Float[np.ndarray, "T 4 4"], scale: float,
                          occluded_fraction: Float[np.ndarray, "T"], in_view: Bool[np.ndarray, "T"],
                          profile: ObjectPoseProfile) -> tuple[Float[np.ndarray, "T 4 4"], Bool[np.ndarray, "T"]]:
    """FoundationPose-like T_cam_obj and validity; lost frames repeat the last valid pose (finite values)."""
    T = len(T_cam_obj)
    out = T_cam_obj.copy()
    out[:, :3, :3] = perturb_rotations(rng, T_cam_obj[:, :3, :3], profile.rot_sigma_rad, profile.noise_smoothing_frames)
    sig = np.array([profile.trans_sigma_m, profile.trans_sigma_m, profile.depth_sigma_m])
    out[:, :3, 3] = scale * T_cam_obj[:, :3, 3] + smooth_noise(rng, (T, 3), 1.0, profile.noise_smoothing_frames) * sig
    lost = dropout_runs(rng, T, profile.loss_probability, profile.loss_run_frames)
    lost |= (occluded_fraction > profile.occluded_loss_fraction) | ~in_view
    lost[0] = False  # registration on the first frame (the prompt frame) succeeds
    valid = ~lost
    for t in range(1, T):
        if not valid[t]:
            out[t] = out[t - 1]
    return out, valid


def simulate_object_mesh(rng: np.random.Generator, vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"],
                         colors: Float[np.ndarray, "V 3"], scale: float, profile: ObjectMeshProfile
                         ) -> tuple[Float[np.ndarray, "V 3"], Int[np.ndarray, "F 3"], Float[np.ndarray, "V 3"], float]:
    """Generated mesh: smoothed, scaled by k (1 + N(0, scale_sigma)) about the origin; returns (v, f, colors, s)."""
    import trimesh

    mesh = trimesh.Trimesh(np.array(vertices, float), np.array(faces), process=False)
    if profile.smoothing_iterations > 0:
        trimesh.smoothing.filter_laplacian(mesh, lamb=profile.smoothing_lambda,
                                           iterations=profile.smoothing_iterations, volume_constraint=True)
    s = float(scale * np.clip(1.0 + rng.normal(0.0, profile.scale_sigma), 0.7, 1.3))
    v = np.asarray(mesh.vertices) * s
    c = np.clip(colors + rng.normal(0.0, profile.color_jitter, 3)[None], 0.0, 1.0)
    return v, np.asarray(faces, np.int64), c, s


def simulate_masks(rng: np.random.Generator, masks: Bool[np.ndarray, "T H W"], profile: MaskProfile
                   ) -> Bool[np.ndarray, "T H W"]:
    """SAM2-like boundary noise: per frame erode (r < 0) or dilate (r > 0) by |r| px and shift by up to a pixel."""
    import cv2

    out = np.zeros_like(masks)
    for t in range(len(masks)):
        m = masks[t].astype(np.uint8)
        r = int(rng.integers(-profile.max_boundary_px, profile.max_boundary_px + 1))
        if r != 0:
            k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * abs(r) + 1, 2 * abs(r) + 1))
            m = cv2.dilate(m, k) if r > 0 else cv2.erode(m, k)
        dx, dy = (int(v) for v in rng.integers(-profile.max_shift_px, profile.max_shift_px + 1, size=2))
        m = np.roll(m, (dy, dx), axis=(0, 1))
        out[t] = m > 0
    return out


def sample_depth_scale_path(rng: np.random.Generator, num_frames: int, fps: float, profile: HandEstimateProfile,
                            first_visible: int = 0) -> Float[np.ndarray, "T"]:
    """s(t) = s0 exp(w(t) + entry(t)) (1 + j(t)) of the HaPTIC-like depth ambiguity, clipped to [min_scale,
    max_scale]; entry(t) = e exp(-(t - first_visible) / entry_decay_frames) from ``first_visible`` on."""
    s0 = 1.0 + rng.normal(0.0, profile.depth_scale_sigma)
    walk = np.cumsum(rng.normal(0.0, profile.depth_drift_sigma_per_sqrt_s / math.sqrt(fps), num_frames))
    walk = gaussian_filter1d(walk, profile.drift_smoothing_frames, mode="nearest") if num_frames > 1 else walk
    walk -= walk[0]
    jitter = smooth_noise(rng, (num_frames,), profile.depth_jitter_sigma, profile.noise_smoothing_frames)
    e = rng.normal(0.0, 1.0) * profile.entry_depth_sigma  # always drawn: presets differing in sigma share streams
    t = np.arange(num_frames, dtype=np.float64) - first_visible
    entry = e * np.exp(-np.clip(t, 0.0, None) / max(profile.entry_decay_frames, 1e-6))
    return np.clip(s0 * np.exp(walk + entry) * (1.0 + jitter), profile.min_scale, profile.max_scale)
