"""Ground-truth grasp synthesis: from a heuristic pre-grasp (palm facing the object from the approach side,
fingers pre-curled) optimize the hand's orientation, root position and finger joints with the object's SDF so
that the fingertip pads touch the surface and no hand vertex penetrates the object or the table; then verify the
result against the exact mesh distance and push the hand out along the approach direction if needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import trimesh
from jaxtyping import Float

from reisom_core.errors import InputError
from reisom_core.geometry import so3
from reisom_core.synth.objects import ObjectAsset
from reisom_core.geometry.sdf import MeshDistance, SdfGrid

FINGER_ZONES = (5, 1, 2, 3, 4)  # contact zones of thumb, index, middle, ring, pinky (zone 0 = palm)
FINGER_JOINTS = {1: (1, 2, 3), 2: (4, 5, 6), 4: (7, 8, 9), 3: (10, 11, 12), 5: (13, 14, 15)}  # zone -> joints
TIP_JOINT = {1: 17, 2: 18, 3: 19, 4: 20, 5: 16}  # zone -> MANO21 fingertip joint


@dataclass
class GraspConfig:
    """Grasp optimization settings (SI units)."""

    iterations: int = 200
    lr: float = 0.004
    sdf_resolution: int = 64
    margin_m: float = 0.0012  # keep hand vertices this far outside the SDF surface
    contact_tol_m: float = 0.003  # a finger touches when its nearest pad vertex is within this distance
    min_finger_contacts: int = 3
    penetration_tol_m: float = 0.0008  # exact mesh check after optimization
    max_attempts: int = 6
    palm_standoff_m: float = 0.012
    w_contact: float = 1.0
    w_penetration: float = 40.0
    w_table: float = 40.0
    w_abduction: float = 0.02
    w_orientation: float = 0.002


@dataclass
class Grasp:
    """A verified grasp in the object frame (MANO params: hand vertices = LBS(hand_pose, betas) + transl)."""

    hand_pose_obj: Float[np.ndarray, "48"]
    transl_obj: Float[np.ndarray, "3"]
    open_hand_pose_obj: Float[np.ndarray, "48"]  # same wrist, fingers open (for the approach)
    betas: Float[np.ndarray, "10"]
    approach_obj: Float[np.ndarray, "3"]  # unit, from the object towards the hand
    finger_distances_m: Float[np.ndarray, "5"]  # thumb..pinky: signed distance of the nearest pad vertex
    min_sdf_m: float  # exact, over all hand vertices
    attempts: int


@dataclass(frozen=True)
class HandFrame:
    """Directions of a hand model at rest: palm normal, finger direction, flexion axes per finger joint."""

    palm_normal: np.ndarray
    finger_dir: np.ndarray
    palm_center: np.ndarray
    root: np.ndarray
    thumb_dir: np.ndarray  # from the middle finger toward the thumb, across the palm
    flex_axes: np.ndarray  # (15, 3) unit axes, positive angle curls toward the palm


def hand_frame(hand_model, betas: torch.Tensor) -> HandFrame:
    """Palm normal (mean normal of the palm contact zone), finger direction and flexion axes at the rest pose."""
    with torch.no_grad():
        out = hand_model(torch.zeros(1, 48), betas, torch.zeros(1, 3))
        verts = out.vertices[0]
        normals = hand_model.vertex_normals(out.vertices)[0]
        joints = out.joints[0].numpy().astype(float)
    cand = hand_model.contact_vertex_ids
    zone = hand_model.contact_zone_of_candidate
    palm_ids = cand[zone == 0]
    n = normals[palm_ids].mean(0).numpy().astype(float)
    n /= np.linalg.norm(n)
    palm_center = verts[palm_ids].mean(0).numpy().astype(float)
    f = joints[4] - joints[0]
    f -= (f @ n) * n
    f /= np.linalg.norm(f)
    thumb = joints[13] - joints[4]
    thumb = _unit(thumb - (thumb @ n) * n - (thumb @ f) * f)
    axes = np.zeros((15, 3))
    for z, js in FINGER_JOINTS.items():
        tip = joints[TIP_JOINT[z]]
        for j in js:
            lever = tip - joints[j]
            want = n if z != 5 else n + 0.7 * _unit(joints[4] - tip)
            a = np.cross(lever, want)
            axes[j - 1] = a / max(np.linalg.norm(a), 1e-9)
    return HandFrame(n, f, palm_center, joints[0], thumb, axes)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _rotation_aligning(n_from: np.ndarray, f_from: np.ndarray, n_to: np.ndarray, f_to: np.ndarray) -> np.ndarray:
    A = np.stack([n_from, f_from, np.cross(n_from, f_from)], 1)
    f_to = _unit(f_to - (f_to @ n_to) * n_to)
    B = np.stack([n_to, f_to, np.cross(n_to, f_to)], 1)
    return B @ A.T


def plan_grasp(rng: np.random.Generator, hand_model, obj: ObjectAsset, approach_obj: Float[np.ndarray, "3"],
               betas: Float[np.ndarray, "10"], table_z_obj: float, config: GraspConfig | None = None) -> Grasp:
    """A contact-rich, penetration-free grasp of ``obj`` from direction ``approach_obj`` (object frame).

    ``table_z_obj`` is the table plane's height in the object frame (hand vertices stay above it). Raises
    InputError when no attempt reaches ``min_finger_contacts`` contacts without penetration.
    """
    config = config or GraspConfig()
    torch_betas = torch.as_tensor(np.asarray(betas, np.float32))
    frame = hand_frame(hand_model, torch_betas)
    sdf = SdfGrid.from_mesh(obj.vertices, obj.faces, resolution=config.sdf_resolution, padding_m=0.04)
    mesh = obj.trimesh()
    exact = MeshDistance(obj.vertices, obj.faces)
    best: Grasp | None = None
    for attempt in range(config.max_attempts):
        # Later attempts perturb the direction and tilt it toward a top grasp (flat objects).
        d = np.asarray(approach_obj, float) + (rng.normal(0, 0.15, 3) if attempt else 0.0)
        d = _unit(d + np.array([0.0, 0.0, 0.4 * max(attempt - 1, 0)]))
        grasp = _attempt(rng, hand_model, obj, mesh, exact, sdf, frame, d, torch_betas, table_z_obj, config, attempt)
        ok = (grasp.min_sdf_m >= -config.penetration_tol_m
              and int((np.abs(grasp.finger_distances_m) <= config.contact_tol_m).sum()) >= config.min_finger_contacts)
        if ok:
            return grasp
        if best is None or _score(grasp, config) > _score(best, config):
            best = grasp
    assert best is not None
    raise InputError(f"object {obj.name!r}: no grasp with {config.min_finger_contacts} finger contacts and no "
                     f"penetration after {config.max_attempts} attempts (best: finger distances "
                     f"{np.round(best.finger_distances_m * 1000, 1).tolist()} mm, min SDF {best.min_sdf_m * 1000:.1f} mm)")


def _score(g: Grasp, config: GraspConfig) -> float:
    return float((np.abs(g.finger_distances_m) <= config.contact_tol_m).sum()) + min(g.min_sdf_m, 0.0) * 100.0


def _attempt(rng, hand_model, obj, mesh, exact, sdf, frame: HandFrame, d: np.ndarray, betas: torch.Tensor,
             table_z: float, config: GraspConfig, attempt: int) -> Grasp:
    # Heuristic pre-grasp: palm faces -d, fingers across d (thumb side up), random roll.
    up = np.array([0.0, 0.0, 1.0])
    across = np.cross(up, d)
    if np.linalg.norm(across) < 1e-3:
        across = np.cross(np.array([1.0, 0.0, 0.0]), d)
    across = _unit(across)
    R = None
    for sign in (1.0, -1.0):
        Rc = _rotation_aligning(frame.palm_normal, frame.finger_dir, -d, sign * across)
        if R is None or (Rc @ frame.thumb_dir) @ up > 0:  # thumb side up
            R = Rc
    roll = rng.uniform(-0.4, 0.4) + (attempt % 4) * (math.pi / 4)  # later attempts turn the fingers across
    R = so3.axis_angle_to_matrix(d * roll) @ R
    hit = _surface_point(mesh, d)
    palm_target = hit + d * config.palm_standoff_m
    root0 = palm_target - R @ (frame.palm_center - frame.root)

    curl = np.zeros(15)
    for z, js in FINGER_JOINTS.items():
        base = np.array([0.25, 0.35, 0.25]) if z == 5 else np.array([0.45, 0.55, 0.35])
        curl[[j - 1 for j in js]] = base * rng.uniform(0.7, 1.2)
    axes = torch.as_tensor(frame.flex_axes, dtype=torch.float32)
    flex = torch.tensor(curl, dtype=torch.float32, requires_grad=True)
    resid = torch.zeros(15, 3, requires_grad=True)
    omega = torch.zeros(3, requires_grad=True)
    root = torch.tensor(root0, dtype=torch.float32, requires_grad=True)
    R0 = torch.as_tensor(R, dtype=torch.float32)
    j_root = torch.as_tensor(frame.root, dtype=torch.float32)
    opt = torch.optim.Adam([{"params": [flex], "lr": 5 * config.lr}, {"params": [resid, omega], "lr": config.lr},
                            {"params": [root], "lr": config.lr}])
    cand = hand_model.contact_vertex_ids
    zone = hand_model.contact_zone_of_candidate
    finger_ids = [cand[zone == z] for z in FINGER_ZONES]

    def pose_of() -> torch.Tensor:
        Rg = so3.axis_angle_to_matrix(omega) @ R0
        fingers = flex[:, None] * axes + resid
        return torch.cat([so3.matrix_to_axis_angle(Rg), fingers.reshape(-1)])[None]

    def forward():
        pose = pose_of()
        out = hand_model(pose, betas, (root - j_root)[None])
        return pose, out

    for it in range(config.iterations):
        opt.zero_grad()
        pose, out = forward()
        v = out.vertices[0]
        s = sdf.sample(v)
        tips = torch.stack([s[ids].min() for ids in finger_ids])
        ramp = min(1.0, (it + 1) / (0.4 * config.iterations))
        l_contact = 0.01 * torch.relu(tips).sum() + (torch.relu(tips) ** 2).sum()
        l_pen = (torch.relu(config.margin_m - s) ** 2).sum()
        l_table = (torch.relu(table_z + 0.002 - v[:, 2]) ** 2).sum()
        l_abd = (resid ** 2).sum() + (torch.relu(-flex) ** 2).sum() + (torch.relu(flex - 1.6) ** 2).sum()
        l_rot = (omega ** 2).sum()
        loss = (config.w_contact * 1e4 * l_contact + ramp * config.w_penetration * 1e4 * l_pen
                + config.w_table * 1e4 * l_table + config.w_abduction * l_abd + config.w_orientation * l_rot)
        loss.backward()
        opt.step()

    with torch.no_grad():
        pose, out = forward()
        v = out.vertices[0].numpy().astype(float)
    root_np = root.detach().numpy().astype(float)
    # Exact verification; push out along d until no vertex is deeper than the tolerance.
    min_sdf = 0.0
    for _ in range(8):
        sd = exact.signed(v)
        min_sdf = float(sd.min())
        table_gap = float(v[:, 2].min() - table_z)
        if min_sdf >= -config.penetration_tol_m * 0.5 and table_gap >= 0.0:
            break
        push = max(-min_sdf + 0.0005, 0.0)
        v = v + d * push
        root_np = root_np + d * push
        if table_gap < 0:
            v[:, 2] += -table_gap + 0.0005
            root_np[2] += -table_gap + 0.0005
    sd = exact.signed(v)
    min_sdf = float(sd.min())
    finger_d = np.array([float(sd[ids.numpy()].min()) for ids in finger_ids])
    pose_np = pose[0].numpy().astype(float)
    open_pose = pose_np.copy()
    open_pose[3:] = (np.asarray(curl)[:, None] * 0.15 * frame.flex_axes).reshape(-1)
    return Grasp(hand_pose_obj=pose_np, transl_obj=root_np - frame.root, open_hand_pose_obj=open_pose,
                 betas=np.asarray(betas, float), approach_obj=d, finger_distances_m=finger_d, min_sdf_m=min_sdf,
                 attempts=attempt + 1)


def _surface_point(mesh: trimesh.Trimesh, d: np.ndarray) -> np.ndarray:
    """First surface point hit by a ray from outside along -d toward the object's centroid (origin)."""
    far = d * (np.linalg.norm(mesh.vertices, axis=1).max() + 0.2)
    locs, _, _ = mesh.ray.intersects_location(far[None], -d[None], multiple_hits=True)
    if len(locs) == 0:
        return mesh.vertices[np.argmax(mesh.vertices @ d)]
    return locs[np.argmin(np.linalg.norm(locs - far, axis=1))]
