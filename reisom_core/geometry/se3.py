"""Rigid transforms (SE(3)) as (..., 4, 4) homogeneous matrices: build, invert, apply, and xyz + quaternion form.

``T_a_b`` maps points in frame b to frame a (``p_a = T_a_b @ p_b``). Functions take torch or numpy (numpy in,
numpy out); leading dimensions broadcast, e.g. ``transform_points`` of (T, 4, 4) with (T, N, 3) or (N, 3).
"""

from __future__ import annotations

import numpy as np
import torch
from jaxtyping import Float

from . import so3
from ._backend import numpy_compatible

Tensor = torch.Tensor


@numpy_compatible
def make_T(R: Float[Tensor, "... 3 3"], t: Float[Tensor, "... 3"]) -> Float[Tensor, "... 4 4"]:
    """[[R, t], [0, 1]]; R and t broadcast against each other."""
    # numpy's broadcasting rule on the shape tuples (the same rule as torch.broadcast_shapes, whose first call in
    # a process imports torch.fx's symbolic shapes and sympy: ~480 modules, ~0.8 s of CPU in the first live window)
    try:
        shape = torch.Size(np.broadcast_shapes(tuple(R.shape[:-2]), tuple(t.shape[:-1])))
    except ValueError as exc:  # the error torch.broadcast_shapes raised
        raise RuntimeError(f"make_T: R {tuple(R.shape)} and t {tuple(t.shape)} do not broadcast: {exc}") from None
    R = R.expand(shape + (3, 3))
    t = t.to(R.dtype).expand(shape + (3,))
    top = torch.cat([R, t[..., None]], -1)
    bottom = torch.zeros(shape + (1, 4), dtype=R.dtype, device=R.device)
    bottom[..., 0, 3] = 1.0
    return torch.cat([top, bottom], -2)


@numpy_compatible
def invert_T(T: Float[Tensor, "... 4 4"]) -> Float[Tensor, "... 4 4"]:
    """Inverse of a rigid transform: [[R^T, -R^T t], [0, 1]] (exact, no general matrix inverse)."""
    Rt = T[..., :3, :3].transpose(-1, -2)
    t = T[..., :3, 3]
    return make_T(Rt, -(Rt @ t[..., None])[..., 0])


@numpy_compatible
def transform_points(T: Float[Tensor, "... 4 4"], p: Float[Tensor, "... N 3"]) -> Float[Tensor, "... N 3"]:
    """Apply T to points: R p + t. T (..., 4, 4) broadcasts against p (..., N, 3)."""
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    return torch.einsum("...ij,...nj->...ni", R, p.to(R.dtype)) + t[..., None, :]


@numpy_compatible
def transform_vectors(T: Float[Tensor, "... 4 4"], v: Float[Tensor, "... N 3"]) -> Float[Tensor, "... N 3"]:
    """Apply only the rotation of T to direction vectors (normals, rays)."""
    return torch.einsum("...ij,...nj->...ni", T[..., :3, :3], v.to(T.dtype))


def fit_rigid(src: Float[np.ndarray, "N 3"], dst: Float[np.ndarray, "N 3"]
              ) -> tuple[Float[np.ndarray, "3 3"], Float[np.ndarray, "3"]]:
    """(R, t) minimising sum ||R src_i + t - dst_i||^2 over rotations (Kabsch, no scale; rows are points).

    numpy only (an SVD of a 3x3 in float64), for fitting a few corresponding points."""
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    cs, cd = src.mean(0), dst.mean(0)
    U, _, Vt = np.linalg.svd((src - cs).T @ (dst - cd))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, cd - R @ cs


@numpy_compatible
def T_to_xyz_wxyz(T: Float[Tensor, "... 4 4"]) -> tuple[Float[Tensor, "... 3"], Float[Tensor, "... 4"]]:
    """(translation xyz, quaternion wxyz with w >= 0) of a transform."""
    return T[..., :3, 3].clone(), so3.matrix_to_quaternion(T[..., :3, :3])


@numpy_compatible
def xyz_wxyz_to_T(xyz: Float[Tensor, "... 3"], wxyz: Float[Tensor, "... 4"]) -> Float[Tensor, "... 4 4"]:
    """Transform from translation xyz and quaternion wxyz (normalized here)."""
    return make_T(so3.quaternion_to_matrix(wxyz), xyz)


@numpy_compatible
def T_to_pose7(T: Float[Tensor, "... 4 4"]) -> Float[Tensor, "... 7"]:
    """Packed (x, y, z, qw, qx, qy, qz)."""
    xyz, q = T_to_xyz_wxyz(T)
    return torch.cat([xyz, q], -1)


@numpy_compatible
def pose7_to_T(pose: Float[Tensor, "... 7"]) -> Float[Tensor, "... 4 4"]:
    """Inverse of ``T_to_pose7``."""
    return xyz_wxyz_to_T(pose[..., :3], pose[..., 3:])


@numpy_compatible
def se3_exp(xi: Float[Tensor, "... 6"]) -> Float[Tensor, "... 4 4"]:
    """Exponential of a twist (v, w) (translation part first): T = [[exp(w), V v], [0, 1]]."""
    v, w = xi[..., :3], xi[..., 3:]
    th2 = (w * w).sum(-1)
    small = th2 < so3.SMALL_ANGLE**2
    th2s = torch.where(small, torch.ones_like(th2), th2)
    th = th2s.sqrt()
    b = torch.where(small, 0.5 - th2 / 24.0, (1 - torch.cos(th)) / th2s)
    c = torch.where(small, 1.0 / 6.0 - th2 / 120.0, (th - torch.sin(th)) / (th2s * th))
    K = so3.skew(w)
    eye = torch.eye(3, dtype=xi.dtype, device=xi.device).expand(K.shape)
    V = eye + b[..., None, None] * K + c[..., None, None] * (K @ K)
    return make_T(so3.axis_angle_to_matrix(w), (V @ v[..., None])[..., 0])


@numpy_compatible
def se3_log(T: Float[Tensor, "... 4 4"]) -> Float[Tensor, "... 6"]:
    """Logarithm of a transform as a twist (v, w), inverse of ``se3_exp``."""
    w = so3.matrix_to_axis_angle(T[..., :3, :3])
    th2 = (w * w).sum(-1)
    small = th2 < so3.SMALL_ANGLE**2
    th2s = torch.where(small, torch.ones_like(th2), th2)
    th = th2s.sqrt()
    # V^-1 = I - K/2 + (1/th^2)(1 - (th/2) cot(th/2)) K^2
    half = 0.5 * th
    d = torch.where(small, 1.0 / 12.0 + th2 / 720.0, (1 - half * torch.cos(half) / torch.sin(half).clamp_min(1e-12)) / th2s)
    K = so3.skew(w)
    eye = torch.eye(3, dtype=T.dtype, device=T.device).expand(K.shape)
    Vinv = eye - 0.5 * K + d[..., None, None] * (K @ K)
    return torch.cat([(Vinv @ T[..., :3, 3:4])[..., 0], w], -1)
