"""Motion scripting for synthetic sequences: the frame timeline (approach, grasp, manipulation, release), the
object's task trajectory (lift, move, rotate, place, pour-like tilt) and the hand's approach/retreat paths, all
built from minimum-jerk segments so velocities and accelerations start and end at zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from jaxtyping import Float
from scipy.spatial.transform import Rotation, Slerp

TASKS = ("lift", "move", "rotate", "place", "pour")
MIN_SEGMENT_S = 0.5


@dataclass(frozen=True)
class Timeline:
    """Frame indices of the phases: the hand reaches the grasp at ``grasp_frame`` (object still static there),
    the object moves during (grasp_frame, manip_end], and the hand lets go over (manip_end, T) when ``release``."""

    num_frames: int
    fps: float
    pregrasp_frame: int
    grasp_frame: int
    manip_end: int
    release: bool

    @property
    def stamps_s(self) -> Float[np.ndarray, "T"]:
        return np.arange(self.num_frames) / self.fps


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile 10 s^3 - 15 s^4 + 6 s^5 on s in [0, 1] (clamped)."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)


def make_timeline(rng: np.random.Generator, num_frames: int, fps: float, task: str) -> Timeline:
    """Split ``num_frames`` into approach (~35-45 %), manipulation and an optional release (place-like tasks)."""
    if num_frames < 12:
        raise ValueError(f"a synthetic sequence needs at least 12 frames, got {num_frames}")
    grasp = int(round(num_frames * rng.uniform(0.35, 0.45)))
    release = task == "place" and rng.random() < 0.7 and num_frames >= 40
    manip_end = num_frames - 1 - (int(round(num_frames * 0.18)) if release else 0)
    pregrasp = max(1, grasp - max(3, int(round(0.25 * grasp))))
    return Timeline(num_frames, fps, pregrasp, grasp, manip_end, bool(release))


@dataclass(frozen=True)
class Keyframe:
    """Object pose keyframe: at ``frame``, T_world_obj = (R, t)."""

    frame: int
    R: Float[np.ndarray, "3 3"]
    t: Float[np.ndarray, "3"]


def interpolate_keyframes(keys: list[Keyframe], num_frames: int) -> Float[np.ndarray, "T 4 4"]:
    """Piecewise minimum-jerk interpolation (translation linear in s, rotation slerp in s); held outside."""
    out = np.zeros((num_frames, 4, 4))
    out[:, 3, 3] = 1.0
    for i in range(num_frames):
        if i <= keys[0].frame:
            k0 = k1 = keys[0]
            s = 0.0
        elif i >= keys[-1].frame:
            k0 = k1 = keys[-1]
            s = 0.0
        else:
            j = max(j for j in range(len(keys)) if keys[j].frame <= i)
            k0, k1 = keys[j], keys[j + 1]
            s = float(min_jerk(np.array((i - k0.frame) / max(k1.frame - k0.frame, 1))))
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([k0.R, k1.R])))
        out[i, :3, :3] = slerp([s]).as_matrix()[0]
        out[i, :3, 3] = (1.0 - s) * k0.t + s * k1.t
    return out


def object_task_trajectory(rng: np.random.Generator, timeline: Timeline, task: str,
                           T_world_obj0: Float[np.ndarray, "4 4"], keep_clear_xy: Float[np.ndarray, "N 2"], approach_xy: Float[np.ndarray, "2"]
                           ) -> Float[np.ndarray, "T 4 4"]:
    """T_world_obj (T, 4, 4) for ``task``: static until the grasp frame, then the task's keyframes.

    The move/place target is chosen on the table, 10-22 cm away, clear of clutter (``keep_clear_xy``) and not behind
    the object as seen from the approach side (``approach_xy``: unit direction from the object to the hand).
    """
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")
    R0, t0 = T_world_obj0[:3, :3], T_world_obj0[:3, 3]
    g, e = timeline.grasp_frame, timeline.manip_end
    span = max(e - g, 4)

    def at(frac: float) -> int:
        return int(round(g + frac * span))

    keys = [Keyframe(g, R0, t0)]
    # Human-paced motion: a segment lasts at least ``MIN_SEGMENT_S``; short manipulations do the task's parts
    # at once (e.g. lift while rotating) instead of one after the other.
    duration = span / timeline.fps
    multi = duration >= 3 * MIN_SEGMENT_S
    pace = float(np.clip(duration / 2.0, 0.7, 1.0))  # shorter manipulations move a little less
    lift = np.array([0.0, 0.0, rng.uniform(0.10, 0.20) * pace])  # DexYCB-like lifts: 0.15-0.3 m/s
    if task == "lift":
        keys += [Keyframe(at(0.8), R0, t0 + lift)]
    elif task in ("move", "place"):
        target = _table_target(rng, t0, keep_clear_xy, approach_xy, pace)
        hop = np.array([0.0, 0.0, rng.uniform(0.05, 0.1)])
        yaw = Rotation.from_rotvec([0.0, 0.0, rng.uniform(-0.4, 0.4) * pace]).as_matrix()
        if multi:
            keys += [Keyframe(at(0.3), R0, t0 + hop), Keyframe(at(0.7), yaw @ R0, target + hop)]
            keys += [Keyframe(at(1.0), yaw @ R0, target)] if task == "place" else []
        elif task == "place":
            keys += [Keyframe(at(0.5), yaw @ R0, target + hop), Keyframe(at(1.0), yaw @ R0, target)]
        else:
            keys += [Keyframe(at(0.9), yaw @ R0, target + hop)]
    elif task == "rotate":
        angle = rng.uniform(math.radians(50), math.radians(110)) * pace * rng.choice([-1.0, 1.0])
        Rz = Rotation.from_rotvec([0.0, 0.0, angle]).as_matrix()
        if multi:
            keys += [Keyframe(at(0.35), R0, t0 + lift), Keyframe(at(0.9), Rz @ R0, t0 + lift)]
        else:
            keys += [Keyframe(at(0.9), Rz @ R0, t0 + lift)]
    elif task == "pour":
        axis_xy = np.array([-approach_xy[1], approach_xy[0]])  # tilt about a horizontal axis across the approach
        angle = rng.uniform(math.radians(60), math.radians(100)) * pace * rng.choice([-1.0, 1.0])
        Rt = Rotation.from_rotvec(np.array([axis_xy[0], axis_xy[1], 0.0]) * angle).as_matrix()
        up = t0 + lift + np.array([0.0, 0.0, 0.02])
        if multi:
            keys += [Keyframe(at(0.3), R0, up), Keyframe(at(0.65), Rt @ R0, up), Keyframe(at(1.0), R0, up)]
        else:
            keys += [Keyframe(at(0.9), Rt @ R0, up)]
    keys = _dedupe(keys)
    return interpolate_keyframes(keys, timeline.num_frames)


def _dedupe(keys: list[Keyframe]) -> list[Keyframe]:
    out = [keys[0]]
    for k in keys[1:]:
        if k.frame > out[-1].frame:
            out.append(k)
    return out


def _table_target(rng: np.random.Generator, t0: np.ndarray, keep_clear_xy: np.ndarray,
                  approach_xy: np.ndarray, pace: float) -> np.ndarray:
    best, best_clear = None, -np.inf
    for _ in range(64):
        a = rng.uniform(0, 2 * math.pi)
        d = np.array([math.cos(a), math.sin(a)])
        if float(d @ approach_xy) < -0.3:  # not straight away from the hand
            continue
        c = t0[:2] + rng.uniform(0.12, 0.25) * pace * d
        clear = np.linalg.norm(keep_clear_xy - c[None], axis=1).min() if len(keep_clear_xy) else 1.0
        if clear > best_clear:
            best, best_clear = c, clear
        if clear > 0.2:
            break
    assert best is not None
    return np.array([best[0], best[1], t0[2]])


def hand_path(timeline: Timeline, start: Float[np.ndarray, "3"], pregrasp: Float[np.ndarray, "3"],
              grasp: Float[np.ndarray, "3"]) -> tuple[Float[np.ndarray, "G 3"], Float[np.ndarray, "G"]]:
    """Root-joint positions for frames 0..grasp_frame (start -> pre-grasp -> grasp, min-jerk each, with a slight
    arc) and the finger-closing weight w in [0, 1] per frame (0 open, 1 grasp pose)."""
    G = timeline.grasp_frame + 1
    pos = np.zeros((G, 3))
    close = np.zeros(G)
    p, g = timeline.pregrasp_frame, timeline.grasp_frame
    for i in range(G):
        if i <= p:
            s = float(min_jerk(np.array(i / max(p, 1))))
            arc = 4.0 * s * (1.0 - s) * np.array([0.0, 0.0, 0.04])
            pos[i] = (1.0 - s) * start + s * pregrasp + arc
        else:
            s = float(min_jerk(np.array((i - p) / max(g - p, 1))))
            pos[i] = (1.0 - s) * pregrasp + s * grasp
        close[i] = float(min_jerk(np.array((i - (p - 0.6 * (g - p))) / max(1.6 * (g - p), 1))))
    close[-1] = 1.0
    return pos, close


def retreat_path(timeline: Timeline, grasp_root: Float[np.ndarray, "3"], away: Float[np.ndarray, "3"]
                 ) -> tuple[Float[np.ndarray, "R 3"], Float[np.ndarray, "R"]]:
    """Root-joint positions and finger-closing weights for the release frames (manip_end, T): the fingers open,
    then the hand moves back along ``away`` (unit) and up."""
    R = timeline.num_frames - 1 - timeline.manip_end
    pos = np.zeros((R, 3))
    close = np.zeros(R)
    for k in range(R):
        s = (k + 1) / R
        close[k] = 1.0 - float(min_jerk(np.array(s / 0.4)))
        m = float(min_jerk(np.array((s - 0.25) / 0.75)))
        pos[k] = grasp_root + m * (0.15 * away + np.array([0.0, 0.0, 0.08]))
    return pos, close
