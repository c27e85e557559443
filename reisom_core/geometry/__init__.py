"""Geometry shared by every stage: rotations and rigid transforms (torch + numpy), pinhole camera, ray casting,
signed distance grids, CPU mask/depth rendering and plane fitting."""

from . import camera, plane, rasterize, raycast, sdf, se3, so3
from .camera import backproject_depth, depth_to_points, pixel_rays, project, voxel_downsample
from .plane import fit_plane_ransac, rotation_normal_to_z
from .rasterize import render_depth, render_depth_posed, render_mask
from .raycast import MeshRaycaster, RayHits
from .sdf import MeshDistance, SdfGrid, signed_distance_exact
from .se3 import invert_T, make_T, transform_points, transform_vectors

__all__ = [
    "camera", "plane", "rasterize", "raycast", "sdf", "se3", "so3",
    "backproject_depth", "depth_to_points", "pixel_rays", "project", "voxel_downsample",
    "fit_plane_ransac", "rotation_normal_to_z",
    "render_depth", "render_depth_posed", "render_mask",
    "MeshRaycaster", "RayHits",
    "MeshDistance", "SdfGrid", "signed_distance_exact",
    "invert_T", "make_T", "transform_points", "transform_vectors",
]
