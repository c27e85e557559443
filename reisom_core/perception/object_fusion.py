"""CPU object model fused from masked depth: Open3D TSDF (VoxelBlockGrid) over the first frames, closed watertight.

Depth outside the (eroded) object mask is dropped, each frame is integrated at its camera pose T_scene_cam, the
zero level set is extracted and closed: a surface seen from one side is extruded away from the cameras (side
walls on its boundary), pymeshfix and then a convex hull of the fused points are the fallbacks. The scale is the depth's, so metric. The model frame is axis-aligned with the scene frame
and centred on the fused points; ``T_cam_obj_ref`` gives its pose in the first fused frame.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import InputError
from ..geometry.camera import depth_to_points
from .config import FusionConfig
from .object_mesh import make_watertight
from ..types import CameraEstimate, Frame, MaskEstimate, ObjectModel


def close_sheet(vertices: np.ndarray, faces: np.ndarray, view_dir: np.ndarray,
                thickness: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Close an open surface seen from one side into a solid: a copy pushed ``thickness`` along ``view_dir``
    (away from the camera) as the back, and side walls along the boundary edges. None when not watertight."""
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=True)
    parts = mesh.split(only_watertight=False)
    if len(parts) > 1:
        mesh = max(parts, key=lambda m: len(m.faces))
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    n = len(v)
    d = np.asarray(view_dir, dtype=np.float64)
    d = d / np.linalg.norm(d)
    # orient the sheet so its normals face the camera (against the viewing direction)
    if np.mean(mesh.face_normals @ d) > 0:
        f = f[:, ::-1]
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = edges[counts[inv.reshape(-1)] == 1]
    sides = np.concatenate([np.stack([boundary[:, 1], boundary[:, 0], boundary[:, 0] + n], 1),
                            np.stack([boundary[:, 1], boundary[:, 0] + n, boundary[:, 1] + n], 1)])
    v2 = np.concatenate([v, v + thickness * d])
    f2 = np.concatenate([f, f[:, ::-1] + n, sides])
    solid = trimesh.Trimesh(v2, f2, process=True)
    if not solid.is_watertight:
        return None
    if solid.volume < 0:
        solid.invert()
    return np.asarray(solid.vertices), np.asarray(solid.faces)


class TsdfFusionModeler:
    """ObjectModeler: TSDF fusion of masked depth over ``config.frames`` frames."""

    def __init__(self, config: FusionConfig | None = None) -> None:
        import open3d as o3d  # noqa: F401  (fail at build time when missing)

        self.config = config or FusionConfig()
        self.name = "tsdf_fusion"
        self._views: list[tuple[Frame, np.ndarray, CameraEstimate]] = []
        self._seen = 0
        self._model: ObjectModel | None = None

    @property
    def ready(self) -> bool:
        return self._model is not None

    def update(self, frame: Frame, mask: MaskEstimate, camera: CameraEstimate) -> ObjectModel | None:
        if self._model is not None:
            return self._model
        self._seen += 1
        if mask.lost or not mask.mask.any() or (self._seen - 1) % max(1, self.config.frame_stride):
            return None
        m = mask.mask.astype(np.uint8)
        if self.config.erode_px > 0:
            k = 2 * self.config.erode_px + 1
            m = cv2.erode(m, np.ones((k, k), np.uint8))
        self._views.append((frame, m > 0, camera))
        if len(self._views) >= self.config.frames:
            self._model = self._fuse()
            self._views = []
        return self._model

    def model(self) -> ObjectModel:
        if self._model is None:
            if not self._views:
                raise InputError("object model (tsdf_fusion): no frame with a valid object mask to fuse")
            self._model = self._fuse()
            self._views = []
        return self._model

    def _fuse(self) -> ObjectModel:
        import open3d as o3d
        import open3d.core as o3c

        # the views of this fusion, fixed now: a fusion that ended meanwhile (model() from another thread, as the
        # live node's end of sequence during its first fusion) clears self._views (this used to end in an
        # IndexError or ValueError on the emptied list)
        views = list(self._views)
        if not views:
            raise InputError("object model (tsdf_fusion): no view to fuse (no frame with a valid object mask and a "
                             "camera pose was taken before the model was asked for)")
        cfg = self.config
        pts_all = []
        for frame, m, cam in views:
            p, _, _ = depth_to_points(cam.depth_m, cam.intrinsics, cam.T_scene_cam, mask=m)
            pts_all.append(p)
        pts = np.concatenate(pts_all) if pts_all else np.zeros((0, 3))
        if len(pts) < cfg.min_points:
            raise InputError(f"object model (tsdf_fusion): only {len(pts)} masked depth points in "
                             f"{len(views)} frames (need {cfg.min_points}); check the prompt and depth")
        # robust centre/extent: drop the 1 % outliers on each axis
        lo, hi = np.percentile(pts, 1, axis=0), np.percentile(pts, 99, axis=0)
        centre = 0.5 * (lo + hi)
        depth_max = float(max(np.nanmax(cam.depth_m[m]) for _, m, cam in views if m.any())) + 0.1
        vbg = o3d.t.geometry.VoxelBlockGrid(
            attr_names=("tsdf", "weight", "color"), attr_dtypes=(o3c.float32, o3c.float32, o3c.float32),
            attr_channels=((1), (1), (3)), voxel_size=cfg.voxel_m, block_resolution=8, block_count=20000,
            device=o3c.Device("CPU:0"))
        for frame, m, cam in views:
            depth = np.where(m, cam.depth_m, 0.0).astype(np.float32)
            depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
            d_img = o3d.t.geometry.Image(o3c.Tensor(depth))
            c_img = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(frame.rgb.astype(np.float32) / 255.0)))
            K = o3c.Tensor(cam.intrinsics.K, dtype=o3c.float64)
            T_cam_scene = o3c.Tensor(np.linalg.inv(cam.T_scene_cam), dtype=o3c.float64)
            blocks = vbg.compute_unique_block_coordinates(d_img, K, T_cam_scene, depth_scale=1.0,
                                                          depth_max=depth_max, trunc_voxel_multiplier=cfg.trunc_voxels)
            vbg.integrate(blocks, d_img, c_img, K, K, T_cam_scene, depth_scale=1.0, depth_max=depth_max,
                          trunc_voxel_multiplier=cfg.trunc_voxels)
        warnings: list[str] = []
        verts = np.zeros((0, 3))
        faces = np.zeros((0, 3), np.int64)
        colors = None
        try:
            mesh = vbg.extract_triangle_mesh(weight_threshold=0.5).to_legacy()
            verts = np.asarray(mesh.vertices, dtype=np.float64)
            faces = np.asarray(mesh.triangles, dtype=np.int64)
            if mesh.has_vertex_colors():
                colors = np.asarray(mesh.vertex_colors, dtype=np.float64)
        except RuntimeError:
            pass
        ok = False
        if len(faces) >= 20:
            import trimesh

            if trimesh.Trimesh(verts, faces, process=True).is_watertight:  # seen from all around
                ok = True
            else:  # one side seen: extrude the observed surface away from the cameras
                view = np.mean([c.T_scene_cam[:3, 3] for _, _, c in views], 0)
                view_dir = centre - view
                ext = np.sort(hi - lo)
                closed = close_sheet(verts, faces, view_dir, thickness=float(np.clip(ext[1], 0.01, 0.3)))
                if closed is not None:
                    verts, faces = closed
                    colors, ok = None, True
                    warnings.append("object model (tsdf_fusion): the unseen back was closed by extruding the "
                                    "observed surface away from the camera")
            if not ok:
                try:
                    v, f, _ = make_watertight(verts, faces)
                    ok = len(f) >= 20 and np.linalg.norm(v.max(0) - v.min(0)) > 0.3 * np.linalg.norm(hi - lo)
                    if ok:
                        verts, faces, colors = v, f, None
                except InputError:
                    ok = False
        if not ok:
            import trimesh

            hull = trimesh.convex.convex_hull(pts[np.all((pts >= lo) & (pts <= hi), axis=1)])
            verts, faces, colors = np.asarray(hull.vertices), np.asarray(hull.faces, np.int64), None
            warnings.append("object model (tsdf_fusion): the TSDF surface could not be closed; using the convex "
                            "hull of the fused points")
        T_scene_obj = np.eye(4)
        T_scene_obj[:3, 3] = centre
        ref = views[0]
        return ObjectModel(verts - centre, faces, source="tsdf_fusion", vertex_colors=colors, watertight=True,
                           T_cam_obj_ref=np.linalg.inv(ref[2].T_scene_cam) @ T_scene_obj,
                           ref_frame_index=ref[0].index, warnings=warnings)
