"""Completion of hand frames the estimator did not see (paper 3.3.3): the motion-prior protocol, its builder and
the kinematic default.

The one place of the motion-prior concept: ``MotionPriorConfig`` (optim.config) configures it, ``MotionPrior`` is
its protocol, ``build_motion_prior(config, context)`` builds the configured one. ``MotionPrior.complete``
returns a full trajectory that equals the input on observed frames. The default ``KinematicCompletion``
interpolates rotations per joint by quaternion slerp and translations by the minimum-jerk (quintic) curve
matching position and velocity at the observed keyframes; leading unobserved frames start from a prescribed
initial pose (see ``MotionPriorConfig``). ``kind: egoallo`` builds the EgoAllo adapter
(``motion_prior_egoallo``), which needs the sequence's camera trajectory: the ``MotionContext`` the optimizer
passes to the builder.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from jaxtyping import Bool, Float

from reisom_core.errors import InputError, ModelUnavailableError

from .config import MotionPriorConfig
from .continuity import min_jerk_profile, slerp_hand_pose
from .motion_prior_egoallo import EgoAlloMotionPrior, load_egoallo  # imports EgoAllo itself only when built


@dataclass
class InitialHandPose:
    """A prescribed hand pose for frame 0 of a completion (same frame as the trajectory it starts)."""

    hand_pose: Float[np.ndarray, "48"]
    transl: Float[np.ndarray, "3"]


@dataclass
class MotionContext:
    """What a prior may condition on besides the hand: the sequence's camera trajectory (frame 0 = the first frame
    of every segment ``complete`` is called with), the hand's side and, when known, the scene cloud (its support
    plane gives the gravity direction)."""

    T_scene_cam: Float[np.ndarray, "T 4 4"]
    side: str = "right"
    scene_points: Float[np.ndarray, "N 3"] | None = None


@runtime_checkable
class MotionPrior(Protocol):
    """Fills unobserved frames of a hand trajectory; observed frames come back unchanged."""

    name: str

    def complete(
        self,
        observed_mask: Bool[np.ndarray, "T"],
        hand_pose: Float[np.ndarray, "T 48"],
        transl: Float[np.ndarray, "T 3"],
        initial_pose: InitialHandPose | None = None,
        stamps_s: Float[np.ndarray, "T"] | None = None,
        approach_dir: Float[np.ndarray, "3"] | None = None,
    ) -> tuple[Float[np.ndarray, "T 48"], Float[np.ndarray, "T 3"]]: ...


def keyframe_velocity(transl: np.ndarray, observed: np.ndarray, t: int, side: int, frames: int) -> np.ndarray:
    """The velocity per frame at keyframe ``t`` from the observations on ``side`` of it (-1 before, +1 after): the
    least-squares slope of the translations over the observed frames among t, t + side, ..., t + side * frames
    (t itself included; ``frames`` 1 = the difference to the adjacent frame). Zero with no observed frame there."""
    n = observed.shape[0]
    idx = [t] + [u for u in range(t + side, t + side * (frames + 1), side) if 0 <= u < n and observed[u]]
    if len(idx) < 2:
        return np.zeros(3)
    x = np.asarray(idx, dtype=np.float64)
    x = x - x.mean()
    y = transl[idx] - transl[idx].mean(0)
    return (x[:, None] * y).sum(0) / float((x * x).sum())


def speed_cap_per_frame(stamps_s, n: int, max_speed_m_s: float) -> float:
    """The largest plausible hand speed in metres per frame: ``max_speed_m_s`` times the median frame period of
    ``stamps_s`` (inf without stamps or with ``max_speed_m_s`` <= 0)."""
    if stamps_s is None or max_speed_m_s <= 0 or n < 2:
        return float("inf")
    st = np.asarray(stamps_s, dtype=np.float64)[:n]
    dt = float(np.median(np.diff(st))) if st.size > 1 else 0.0
    return max_speed_m_s * dt if dt > 0 and np.isfinite(dt) else float("inf")


def cap_speed(v: np.ndarray, vmax: float) -> np.ndarray:
    """``v`` (per frame) shortened to at most ``vmax``, its direction kept."""
    sp = float(np.linalg.norm(v))
    return v * (vmax / sp) if sp > vmax else v


def bounded_leading_fill(p0: np.ndarray, p1: np.ndarray, v1: np.ndarray, f: int, radius: float,
                         iterations: int = 20) -> np.ndarray:
    """Frames 0..f-1 of the leading fill: the minimum-jerk curve from ``p0`` (at rest, frame 0) to ``p1`` (frame
    f) with end velocity ``v1`` (per frame), that velocity shortened (bisection on its length) until no frame is
    farther than ``radius`` from ``p1``: the fill stays within the distance of its own start from the first
    observation (the excursion an end velocity times the fill's length would add is what the observations do not
    support). At ``v1`` = 0 the curve is a straight segment from p0 to p1, inside the bound."""
    ts = np.arange(0, f)
    s = ts / f

    def curve(c: float) -> np.ndarray:
        return _quintic(p0, np.zeros(3), p1, c * v1, s, float(f))

    out = curve(1.0)
    if not np.isfinite(radius) or np.linalg.norm(out - p1, axis=1).max(initial=0.0) <= radius + 1e-9:
        return out
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if np.linalg.norm(curve(mid) - p1, axis=1).max(initial=0.0) <= radius + 1e-9:
            lo = mid
        else:
            hi = mid
    return curve(lo)


def _quintic(p0, v0, p1, v1, s, duration):
    """Minimum-jerk (quintic Hermite, zero end accelerations) from (p0, v0) to (p1, v1); v per frame, s in [0, 1]."""
    s = np.asarray(s, dtype=np.float64)[:, None]
    s3, s4, s5 = s**3, s**4, s**5
    h0 = 1 - 10 * s3 + 15 * s4 - 6 * s5
    h1 = s - 6 * s3 + 8 * s4 - 3 * s5
    h4 = -4 * s3 + 7 * s4 - 3 * s5
    h5 = 10 * s3 - 15 * s4 + 6 * s5
    return h0 * p0 + h1 * duration * v0 + h4 * duration * v1 + h5 * p1


class KinematicCompletion:
    """Slerp + minimum-jerk completion (the default prior; frames are uniformly spaced in time)."""

    name = "kinematic"

    def __init__(self, config: MotionPriorConfig | None = None):
        self.config = config or MotionPriorConfig()

    def initial_pose(
        self,
        observed_mask: np.ndarray,
        hand_pose: np.ndarray,
        transl: np.ndarray,
        approach_dir: np.ndarray | None = None,
    ) -> InitialHandPose:
        """The prescribed start: the first observed pose, fingers relaxed, set back along the approach direction
        (with ``extrapolate_speed``: by the first observed speed times the leading frames, at most
        ``approach_distance_m``; held when the hand does not move in its first observations).

        The approach direction is the direction of the first observed motion (first to up to fifth observed
        translation); when the hand does not move there, ``approach_dir`` (e.g. the camera ray to the hand) is
        used, else the start holds the first observed translation.
        """
        obs = np.flatnonzero(observed_mask)
        f = int(obs[0])
        pose = hand_pose[f].astype(np.float64).copy()
        pose[3:] *= 1.0 - float(self.config.relax_fingers)  # axis-angle scaling = slerp towards the flat hand
        direction = None
        distance = float(self.config.approach_distance_m)
        if obs.size > 1:
            last = obs[min(4, obs.size - 1)]
            d = transl[last] - transl[f]
            if np.linalg.norm(d) > 1e-3:
                direction = d / np.linalg.norm(d)
                if self.config.extrapolate_speed:
                    # back along the first observed motion at its speed over the f leading frames, capped
                    distance = min(distance, float(np.linalg.norm(d)) / float(last - f) * f)
        if direction is None and approach_dir is not None and np.linalg.norm(approach_dir) > 0:
            direction = np.asarray(approach_dir, dtype=np.float64) / np.linalg.norm(approach_dir)
            if self.config.extrapolate_speed:
                distance = 0.0  # no observed motion: nothing says how far back the hand was; hold it
        start = transl[f].astype(np.float64).copy()
        if direction is not None:
            start = start - distance * direction
        return InitialHandPose(pose, start)

    def complete(self, observed_mask, hand_pose, transl, initial_pose=None, stamps_s=None, approach_dir=None):
        observed_mask = np.asarray(observed_mask, dtype=bool)
        hand_pose = np.asarray(hand_pose, dtype=np.float64).copy()
        transl = np.asarray(transl, dtype=np.float64).copy()
        n = observed_mask.shape[0]
        obs = np.flatnonzero(observed_mask)
        if obs.size == 0:
            raise InputError("motion completion: the hand is not observed in any frame of the segment")

        vmax = speed_cap_per_frame(stamps_s, n, float(self.config.max_hand_speed_m_s))

        def vel(t: int, side: int) -> np.ndarray:
            return cap_speed(keyframe_velocity(transl, observed_mask, t, side, int(self.config.velocity_frames)),
                             vmax)

        # interior gaps
        for a, b in zip(obs[:-1], obs[1:]):
            if b - a <= 1:
                continue
            ts = np.arange(a + 1, b)
            s = (ts - a) / (b - a)
            hand_pose[ts] = slerp_hand_pose(hand_pose[a], hand_pose[b], s)
            transl[ts] = _quintic(transl[a], vel(a, -1), transl[b], vel(b, +1), s, float(b - a))
        # leading frames: from the prescribed initial pose at frame 0 to the first observation
        f = int(obs[0])
        if f > 0:
            init = initial_pose or self.initial_pose(observed_mask, hand_pose, transl, approach_dir)
            ts = np.arange(0, f)
            s = ts / f
            hand_pose[ts] = slerp_hand_pose(np.asarray(init.hand_pose, dtype=np.float64), hand_pose[f],
                                        min_jerk_profile(s))
            if self.config.leading == "hold":
                transl[ts] = transl[f]
            else:
                p0 = np.asarray(init.transl, dtype=np.float64)
                v_lead = cap_speed(keyframe_velocity(transl, observed_mask, f, +1,
                                                     int(self.config.leading_velocity_frames)), vmax)
                transl[ts] = bounded_leading_fill(p0, transl[f], v_lead, f,
                                                  float(np.linalg.norm(p0 - transl[f])) if
                                                  self.config.bound_leading else float("inf"))
        # trailing frames: hold the last observation
        last = int(obs[-1])
        if last < n - 1:
            hand_pose[last + 1 :] = hand_pose[last]
            transl[last + 1 :] = transl[last]
        return hand_pose, transl


def require_motion_prior(config: MotionPriorConfig) -> None:
    """Fail now, with ModelUnavailableError naming what to install, when the configured prior cannot be built
    (EgoAllo not installed or not configured); the CLI calls this before any perception runs."""
    if config.kind == "egoallo":
        load_egoallo(config)
    elif config.kind != "kinematic":
        raise ModelUnavailableError(f"motion_prior.kind: unknown motion prior {config.kind!r} (kinematic, egoallo)")


def build_motion_prior(config: MotionPriorConfig | None = None, context: MotionContext | None = None) -> MotionPrior:
    """The configured prior: ``kinematic`` (this module) or ``egoallo`` (``motion_prior_egoallo``, which needs
    ``context``; ModelUnavailableError naming what to install where EgoAllo is not installed)."""
    config = config or MotionPriorConfig()
    if config.kind == "kinematic":
        return KinematicCompletion(config)
    if config.kind == "egoallo":
        return EgoAlloMotionPrior(config, context, KinematicCompletion(config))
    raise ModelUnavailableError(f"motion_prior.kind: unknown motion prior {config.kind!r} (kinematic, egoallo)")
