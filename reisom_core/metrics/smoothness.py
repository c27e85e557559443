"""Motion smoothness: jerk magnitude of joint trajectories (GVHMR's ``compute_jitter`` definition and scale)."""

from __future__ import annotations

import numpy as np
from jaxtyping import Bool, Float

from ..errors import InputError

JM_UNIT = "10 m/s^3"  # the unit jerk_magnitude reports in


def jerk_per_frame(joints: Float[np.ndarray, "T J 3"], fps: float) -> Float[np.ndarray, "T-3 J"]:
    """|x[t+3] - 3 x[t+2] + 3 x[t+1] - x[t]| * fps^3 (m/s^3) for t = 0..T-4, per joint; joints in metres."""
    x = np.asarray(joints, np.float64)
    if x.ndim != 3 or x.shape[-1] != 3:
        raise InputError(f"jerk: joints must be (T, J, 3), got {x.shape}")
    if fps <= 0:
        raise InputError(f"jerk: fps must be > 0, got {fps}")
    d3 = x[3:] - 3.0 * x[2:-1] + 3.0 * x[1:-2] - x[:-3]
    return np.linalg.norm(d3, axis=-1) * float(fps) ** 3


def jerk_magnitude(
    joints: Float[np.ndarray, "T J 3"], fps: float, frames: Bool[np.ndarray, "T"] | None = None
) -> float:
    """Jerk magnitude JM in units of 10 m/s^3 (GVHMR's scale: m/s^3 divided by 10).

    The third finite difference of each joint's position (metres) times fps^3 gives jerk in m/s^3; its norm is
    averaged over joints and over every window of 4 consecutive frames (all inside ``frames`` when given, e.g.
    the interaction stage), then divided by 10. A constant-velocity or constant-acceleration motion gives 0; a
    cubic x(t) = c t^3 gives 6 c / 10. The paper labels JM "mm/s^3" but its values (~1-2) match this scale.
    Returns NaN when fewer than 4 (consecutive, selected) frames exist: jerk needs 4 samples.
    """
    x = np.asarray(joints, np.float64)
    if x.ndim != 3 or x.shape[-1] != 3:
        raise InputError(f"jerk_magnitude: joints must be (T, J, 3), got {x.shape}")
    if x.shape[0] < 4:
        return float("nan")
    j = jerk_per_frame(x, fps)
    if frames is not None:
        sel = np.asarray(frames, bool).reshape(-1)
        if sel.shape != (x.shape[0],):
            raise InputError(f"jerk_magnitude: frames must be ({x.shape[0]},), got {sel.shape}")
        win = sel[3:] & sel[2:-1] & sel[1:-2] & sel[:-3]
        if not win.any():
            return float("nan")
        j = j[win]
    return float(j.mean() / 10.0)
