"""Rotations (SO(3)): axis-angle, quaternion (w, x, y, z), 6D and matrix forms, geodesic angle, mean and slerp.

The one rotation module of reisom: the hand's skinning, the optimizer's losses, exports and perception all call
these functions (rigid transforms built on them are in ``se3``). Every function is written once in torch
(differentiable, stable near angle 0 and near pi) and accepts numpy arrays as well, returning numpy then (see
``_backend.numpy_compatible``); torch inputs go straight to the torch code, so hot loops pay no conversion.
Leading dimensions broadcast. Quaternions are Hamilton, scalar first (w, x, y, z), unit norm;
``matrix_to_quaternion`` returns w >= 0.
"""

from __future__ import annotations

import torch
from jaxtyping import Float

from ._backend import numpy_compatible

Tensor = torch.Tensor

# Below this angle (rad) truncated Taylor series replace the closed forms. The omitted terms are O(th^4) ~ 1e-16
# relative, exact in float64, and in float32 the closed forms' 1 - cos(th) has already lost all its digits here.
SMALL_ANGLE = 1e-4
_SMALL = SMALL_ANGLE


def _skew(v: Float[Tensor, "... 3"]) -> Float[Tensor, "... 3 3"]:
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], dim=-1).reshape(v.shape[:-1] + (3, 3))


@numpy_compatible
def skew(v: Float[Tensor, "... 3"]) -> Float[Tensor, "... 3 3"]:
    """The cross-product matrix [v]x with [v]x @ u == v x u."""
    return _skew(v)


@numpy_compatible
def axis_angle_to_matrix(aa: Float[Tensor, "... 3"]) -> Float[Tensor, "... 3 3"]:
    """Rodrigues' formula R = I + a [w]x + b [w]x^2; a = sin(th)/th, b = (1 - cos th)/th^2 (Taylor near 0)."""
    th2 = (aa * aa).sum(-1)
    small = th2 < _SMALL**2
    th2_safe = torch.where(small, torch.ones_like(th2), th2)
    th = th2_safe.sqrt()
    a = torch.where(small, 1.0 - th2 / 6.0, torch.sin(th) / th)
    b = torch.where(small, 0.5 - th2 / 24.0, (1.0 - torch.cos(th)) / th2_safe)
    K = _skew(aa)
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device).expand(K.shape)
    return eye + a[..., None, None] * K + b[..., None, None] * (K @ K)


@numpy_compatible
def matrix_to_quaternion(R: Float[Tensor, "... 3 3"]) -> Float[Tensor, "... 4"]:
    """Rotation matrix -> unit quaternion (w, x, y, z) with w >= 0 (Shepperd: the best-conditioned of 4 forms)."""
    m00, m01, m02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    m10, m11, m12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    m20, m21, m22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    # 4 q_i^2 for i = w, x, y, z.
    q2 = torch.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    # Candidate quaternions scaled by 4 q_i (row i computed from the large component q_i).
    cands = torch.stack(
        [
            torch.stack([q2[..., 0], m21 - m12, m02 - m20, m10 - m01], -1),
            torch.stack([m21 - m12, q2[..., 1], m10 + m01, m02 + m20], -1),
            torch.stack([m02 - m20, m10 + m01, q2[..., 2], m12 + m21], -1),
            torch.stack([m10 - m01, m02 + m20, m21 + m12, q2[..., 3]], -1),
        ],
        -2,
    )
    best = q2.argmax(-1)
    denom = 2.0 * q2.clamp_min(1e-12).sqrt()  # 4 |q_i|
    idx = best[..., None, None].expand(best.shape + (1, 4))
    q = cands.gather(-2, idx).squeeze(-2) / denom.gather(-1, best[..., None])
    q = q / q.norm(dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)


@numpy_compatible
def quaternion_to_matrix(q: Float[Tensor, "... 4"]) -> Float[Tensor, "... 3 3"]:
    """Quaternion (w, x, y, z) -> rotation matrix; the input is normalized first."""
    q = q / q.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        -1,
    ).reshape(q.shape[:-1] + (3, 3))


@numpy_compatible
def quaternion_to_axis_angle(q: Float[Tensor, "... 4"]) -> Float[Tensor, "... 3"]:
    """Quaternion (w, x, y, z) -> axis-angle with angle in [0, pi] (stable near 0 and near pi)."""
    q = q / q.norm(dim=-1, keepdim=True)
    q = torch.where(q[..., :1] < 0, -q, q)
    w, v = q[..., 0], q[..., 1:]
    s2 = (v * v).sum(-1)
    small = s2 < _SMALL**2
    s = torch.where(small, torch.ones_like(s2), s2).sqrt()
    th = 2.0 * torch.atan2(s, w)
    # th / s -> 2 / w (1 + s^2 / (3 w^2) ...) as s -> 0 (w -> 1).
    scale = torch.where(small, 2.0 / w * (1.0 - s2 / (3.0 * w * w)), th / s)
    return v * scale[..., None]


@numpy_compatible
def axis_angle_to_quaternion(aa: Float[Tensor, "... 3"]) -> Float[Tensor, "... 4"]:
    """Axis-angle -> quaternion (w, x, y, z)."""
    th2 = (aa * aa).sum(-1)
    small = th2 < _SMALL**2
    th = torch.where(small, torch.ones_like(th2), th2).sqrt()
    half_sinc = torch.where(small, 0.5 - th2 / 48.0, torch.sin(0.5 * th) / th)
    w = torch.where(small, 1.0 - th2 / 8.0, torch.cos(0.5 * th))
    return torch.cat([w[..., None], aa * half_sinc[..., None]], -1)


@numpy_compatible
def matrix_to_axis_angle(R: Float[Tensor, "... 3 3"]) -> Float[Tensor, "... 3"]:
    """Rotation matrix -> axis-angle (the SO(3) log), angle in [0, pi]; goes through the quaternion for stability."""
    return quaternion_to_axis_angle(matrix_to_quaternion(R))


@numpy_compatible
def quaternion_multiply(q1: Float[Tensor, "... 4"], q2: Float[Tensor, "... 4"]) -> Float[Tensor, "... 4"]:
    """Hamilton product q1 * q2 (the rotation q2 then q1), both (w, x, y, z)."""
    w1, x1, y1, z1 = q1.unbind(-1)
    w2, x2, y2, z2 = q2.unbind(-1)
    return torch.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        -1,
    )


@numpy_compatible
def geodesic_angle(R1: Float[Tensor, "... 3 3"], R2: Float[Tensor, "... 3 3"]) -> Float[Tensor, "..."]:
    """Angle (rad, in [0, pi]) of the relative rotation R1^T R2: atan2(|sin|, cos), accurate at 0 and pi."""
    Rr = R1.transpose(-1, -2) @ R2
    c = 0.5 * (Rr[..., 0, 0] + Rr[..., 1, 1] + Rr[..., 2, 2] - 1.0)
    sv = torch.stack([Rr[..., 2, 1] - Rr[..., 1, 2], Rr[..., 0, 2] - Rr[..., 2, 0], Rr[..., 1, 0] - Rr[..., 0, 1]], -1)
    s = 0.5 * sv.norm(dim=-1)
    # Near pi the antisymmetric part vanishes; the quaternion route keeps full precision there.
    near_pi = c < -0.99
    ang_q = quaternion_to_axis_angle(matrix_to_quaternion(Rr)).norm(dim=-1)
    return torch.where(near_pi, ang_q, torch.atan2(s, c))


@numpy_compatible
def project_to_so3(M: Float[Tensor, "... 3 3"]) -> Float[Tensor, "... 3 3"]:
    """The nearest rotation (Frobenius) to a 3x3 matrix: U diag(1, 1, det(U V^T)) V^T."""
    U, _, Vh = torch.linalg.svd(M)
    d = torch.linalg.det(U @ Vh)
    D = torch.ones(M.shape[:-2] + (3,), dtype=M.dtype, device=M.device)
    D = torch.cat([D[..., :2], d[..., None]], -1)
    return (U * D[..., None, :]) @ Vh


@numpy_compatible
def rotation_mean(
    R: Float[Tensor, "N 3 3"], weights: Float[Tensor, "N"] | None = None
) -> Float[Tensor, "3 3"]:
    """Chordal L2 mean of N rotations: the rotation nearest (Frobenius) to the weighted sum of the matrices.

    Minimizes sum_i w_i ||R - R_i||_F^2 over SO(3); always a proper rotation (det +1). Weights need not sum to 1.
    """
    if weights is None:
        M = R.sum(-3)
    else:
        M = (weights[..., None, None].to(R.dtype) * R).sum(-3)
    return project_to_so3(M)


@numpy_compatible
def slerp(
    R0: Float[Tensor, "... 3 3"], R1: Float[Tensor, "... 3 3"], t: Float[Tensor, "..."] | float
) -> Float[Tensor, "... 3 3"]:
    """Geodesic interpolation R0 exp(t log(R0^T R1)); t = 0 gives R0, t = 1 gives R1 (shorter arc)."""
    t = torch.as_tensor(t, dtype=R0.dtype, device=R0.device)
    w = matrix_to_axis_angle(R0.transpose(-1, -2) @ R1)
    return R0 @ axis_angle_to_matrix(w * t[..., None])


@numpy_compatible
def quaternion_slerp(
    q0: Float[Tensor, "... 4"], q1: Float[Tensor, "... 4"], t: Float[Tensor, "..."] | float
) -> Float[Tensor, "... 4"]:
    """Spherical linear interpolation of unit quaternions (w, x, y, z) along the shorter arc."""
    t = torch.as_tensor(t, dtype=q0.dtype, device=q0.device)
    q0 = q0 / q0.norm(dim=-1, keepdim=True)
    q1 = q1 / q1.norm(dim=-1, keepdim=True)
    d = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(d < 0, -q1, q1)
    d = d.abs().clamp(max=1.0)
    th = torch.acos(d)
    sin_th = torch.sin(th)
    small = sin_th < 1e-6
    tt = t[..., None]
    a = torch.where(small, 1.0 - tt, torch.sin((1.0 - tt) * th) / torch.where(small, torch.ones_like(sin_th), sin_th))
    b = torch.where(small, tt, torch.sin(tt * th) / torch.where(small, torch.ones_like(sin_th), sin_th))
    q = a * q0 + b * q1
    return q / q.norm(dim=-1, keepdim=True)


@numpy_compatible
def matrix_to_rotation_6d(R: Float[Tensor, "... 3 3"]) -> Float[Tensor, "... 6"]:
    """Zhou et al. (CVPR 2019) 6D form: the first two columns of R, concatenated (c0, c1)."""
    return torch.cat([R[..., :, 0], R[..., :, 1]], -1)


@numpy_compatible
def rotation_6d_to_matrix(d6: Float[Tensor, "... 6"]) -> Float[Tensor, "... 3 3"]:
    """6D -> rotation by Gram-Schmidt: b1 = a1/|a1|, b2 = unit(a2 - (b1.a2) b1), b3 = b1 x b2 (columns)."""
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 / a1.norm(dim=-1, keepdim=True)
    b2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = b2 / b2.norm(dim=-1, keepdim=True)
    b3 = torch.linalg.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], -1)


@numpy_compatible
def rotation_between_vectors(a: Float[Tensor, "... 3"], b: Float[Tensor, "... 3"]) -> Float[Tensor, "... 3 3"]:
    """The smallest rotation R with R @ unit(a) == unit(b) (a half-turn about an axis normal to a if b = -a)."""
    a = a / a.norm(dim=-1, keepdim=True)
    b = b / b.norm(dim=-1, keepdim=True)
    axis = torch.linalg.cross(a, b, dim=-1)
    s = axis.norm(dim=-1)
    c = (a * b).sum(-1)
    ang = torch.atan2(s, c)
    # For antiparallel vectors pick any axis perpendicular to a.
    ex = torch.zeros_like(a)
    ex[..., 0] = 1.0
    ey = torch.zeros_like(a)
    ey[..., 1] = 1.0
    helper = torch.where((a[..., :1].abs() < 0.9), ex, ey)
    perp = torch.linalg.cross(a, helper, dim=-1)
    perp = perp / perp.norm(dim=-1, keepdim=True)
    safe_s = torch.where(s < 1e-12, torch.ones_like(s), s)
    unit_axis = torch.where((s < 1e-9)[..., None], perp, axis / safe_s[..., None])
    return axis_angle_to_matrix(unit_axis * ang[..., None])
