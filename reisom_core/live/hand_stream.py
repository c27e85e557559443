"""The live hand stream: the hand states a live graph publishes at once, before any window refines them.

``LiveHandStream`` takes the live inputs decoded once, as they arrive (camera poses from the scene stage, object
poses from the pose stage, the scene cloud and object model once, the hand stage's hands per frame), and gives:

* the side to publish (``choose_side``): the one the node was told (``--side``), else the side the windows
  reconstruct, else, once the object has a pose on a hand-stage frame, the hand that manipulates the object (the
  offline choice, ``hand.manipulating``: contact frames, then median distance, over the frames so far), and
  before that the side the detector labelled most often; the reason says which and why;
* the stream's world frame as soon as the object has a pose (``world_frame``: ``optim.world_frame`` from the
  object's first tracked position, the camera pose there and the scene cloud, or the plane the object rests on);
* the perceived states of a hand-stage frame (``perceive``): the perceived hand moved into its frame (below) by
  the camera pose at its stamp (interpolated, or held from the scene stage's newest frame within ``hold_s``), after
  the camera frames the hand stage skipped since its previous perceived hand (interpolated between the two, not
  observed; at most ``max_gap_s`` apart), each labelled with its stage (interaction after a carried grasp).

Frames (``HandStateFrame.frame_id`` of each state; ``frame_for``): ``world`` (topics.FRAME_WORLD, object-centred,
z up) once the world frame is fixed; before that (the object model and its first pose take seconds) ``scene``
(topics.FRAME_SCENE, the scene stage's frame: its first camera's, which for a static camera is the camera
itself), so a state goes out with the first hand-stage frame instead of waiting for the object; and, where no
camera pose of the scene stage is in reach yet, the camera optical frame (topics.FRAME_CAMERA) of the state's own
stamp, without interpolation (an observed hand only). ``world -> scene`` goes out on /tf_static when the world
frame is fixed and ``scene -> camera`` on /tf from the scene stage, so a viewer can put every state in one frame;
a window then publishes each frame's refined state in ``world``. ``immediate_frames`` off: world only.
Units: m, rad, ns stamps.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
from jaxtyping import Float

from reisom_core import topics as T
from reisom_core.io.convert.result import HandStateFrame
from reisom_core.optim.config import WorldFrameConfig
from reisom_core.optim.window_carry import interpolate_hands, perceived_in_world
from reisom_core.perception.stage_alignment import AlignmentConfig, interpolate_poses


@dataclass
class HandStreamConfig:
    """How far the stream carries a stage's output to a perceived hand."""

    max_gap_s: float = 0.5  # interpolate between perceived hands / camera poses at most this far apart
    hold_s: float = 0.5  # a perceived hand's camera pose: held from the scene stage's nearest frame this long
    contact_m: float = 0.03  # the side choice: a hand within this of the object surface is in contact
    immediate_frames: bool = True  # states before the world frame: in the scene frame, or the camera's where no
    # camera pose is in reach (False: wait for the world frame and a camera pose, nothing earlier)


@dataclass
class SideChoice:
    side: str | None  # None: no hand seen yet
    reason: str
    basis: str = "none"  # configured, windows, manipulating (proximity and contact), labels (detector majority)


@dataclass
class WorldFrameFix:
    """The stream's world frame, fixed at the object's first tracked pose."""

    T_world_scene: Float[np.ndarray, "4 4"]
    stamp_ns: int  # the object pose it was fixed at
    warnings: list[str] = field(default_factory=list)


@dataclass
class _Perceived:
    """The previous perceived hand: its estimate (camera frame), rest wrist and camera pose (None: none in reach)."""

    stamp_ns: int
    hand: Any
    root: np.ndarray
    T_scene_cam: np.ndarray | None


class LiveHandStream:
    """The decoded live inputs of one stream and the hand states they give (thread-safe)."""

    def __init__(self, config: HandStreamConfig | None = None, world: WorldFrameConfig | None = None,
                 side: str | None = None) -> None:
        self.config = config or HandStreamConfig()
        self.world_config = world or WorldFrameConfig()
        self.side = side or None  # the side the node was told; None: chosen
        self._lock = threading.Lock()
        self.reset()

    def reset(self) -> None:
        """A new stream: forget every input and state."""
        with self._lock:
            self._frames: set[int] = set()
            self._camera: dict[int, np.ndarray] = {}
            self._objects: dict[int, np.ndarray] = {}
            self._hands: dict[int, list[Any]] = {}
            self._scene_points: np.ndarray | None = None
            self._object_vertices: np.ndarray | None = None
            self._stated: set[int] = set()
            self._last: _Perceived | None = None
            self._sides_seen: dict[str, int] = {}

    # --- inputs (decoded once, as each message arrives) ------------------------------------------------------
    def add_frame(self, stamp_ns: int) -> None:
        """A camera frame exists (its first message arrived): a skipped frame a perceived hand may fill."""
        with self._lock:
            self._frames.add(int(stamp_ns))

    def add_camera_pose(self, stamp_ns: int, T_scene_cam: Float[np.ndarray, "4 4"]) -> None:
        with self._lock:
            self._camera[int(stamp_ns)] = np.asarray(T_scene_cam, np.float64)

    def add_object_pose(self, stamp_ns: int, T_cam_obj: Float[np.ndarray, "4 4"]) -> None:
        """The pose stage's object pose of a frame (non-finite: lost there)."""
        with self._lock:
            self._objects[int(stamp_ns)] = np.asarray(T_cam_obj, np.float64)

    def set_scene_points(self, points: Float[np.ndarray, "N 3"] | None) -> None:
        with self._lock:
            self._scene_points = None if points is None else np.asarray(points, np.float64)

    def set_object_vertices(self, vertices_obj: Float[np.ndarray, "V 3"]) -> None:
        with self._lock:
            self._object_vertices = np.asarray(vertices_obj, np.float64)

    def add_hands(self, stamp_ns: int, hands: Sequence[Any]) -> list[Any]:
        """The hand stage's hands of a frame (objects with side, valid, confidence, hand_pose, betas, transl_cam,
        joints_cam, hand_model, as ``io.convert.HandFrame``); returns the valid ones."""
        seen = [h for h in hands if h.valid]
        with self._lock:
            self._hands[int(stamp_ns)] = seen
            for h in seen:
                self._sides_seen[h.side] = self._sides_seen.get(h.side, 0) + 1
        return seen

    # --- what the stream gives ---------------------------------------------------------------------------------
    def choose_side(self, window_side: str | None = None) -> SideChoice:
        """The side to publish, and why (see the module docstring)."""
        if self.side:
            return SideChoice(self.side, f"the {self.side} hand, as configured", "configured")
        if window_side:
            return SideChoice(window_side, f"the {window_side} hand, the side the windows reconstruct", "windows")
        with self._lock:
            seen = dict(self._sides_seen)
            hands = {s: list(h) for s, h in self._hands.items() if h}
            camera, objects = dict(self._camera), dict(self._objects)
            vertices = self._object_vertices
        if not seen:
            return SideChoice(None, "no hand seen yet")
        manipulating = self._manipulating(hands, camera, objects, vertices)
        if manipulating is not None:
            return manipulating
        side = max(seen, key=seen.get)
        return SideChoice(side, f"the {side} hand, labelled most often by the hand stage ({seen[side]} of "
                                f"{sum(seen.values())} detections), until the object has a pose to measure "
                                "which hand manipulates it", "labels")

    def _manipulating(self, hands: dict[int, list[Any]], camera: dict[int, np.ndarray],
                      objects: dict[int, np.ndarray], vertices: np.ndarray | None) -> SideChoice | None:
        """The offline choice (hand.manipulating) over the hand-stage frames so far, the object pose interpolated
        onto them as a window's timeline has it; None while no such frame has an object pose."""
        from reisom_core.errors import InputError
        from reisom_core.hand.manipulating import choose_manipulating_side

        from .timeline import align_live_timeline

        if vertices is None or not camera or not any(np.all(np.isfinite(P)) for P in objects.values()):
            return None
        stamps = np.array(sorted(hands), np.int64)
        cam_stamps, pose_stamps = sorted(camera), sorted(objects)
        try:
            line = align_live_timeline(stamps, stamps, np.array(cam_stamps, np.int64),
                                       np.stack([camera[s] for s in cam_stamps]), np.array(pose_stamps, np.int64),
                                       np.stack([objects[s] for s in pose_stamps]), "hand", self._alignment())
        except InputError:  # no camera pose near any hand frame yet
            return None
        if not line.object_valid.any():
            return None
        choice = choose_manipulating_side([hands[int(s)] for s in line.stamps_ns], line.T_cam_obj,
                                          line.object_valid, vertices, self.config.contact_m)
        return SideChoice(choice.side, f"{choice.reason}, over the {len(line.stamps_ns)} hand-stage frames so far "
                                       "(the hand that manipulates the object, as offline)", "manipulating")

    def world_frame(self) -> WorldFrameFix | None:
        """The world frame at the object's first tracked pose with a camera pose in reach, or None while there is
        none (no object model, no finite object pose, no camera pose near one)."""
        from reisom_core.optim.world_frame import support_points, world_from_scene

        with self._lock:
            objects = dict(self._objects)
            camera = dict(self._camera)
            points, vertices = self._scene_points, self._object_vertices
        if not objects or not camera or vertices is None:
            return None
        cam_stamps = np.array(sorted(camera), np.int64)
        T_cams = np.stack([camera[s] for s in cam_stamps])
        for stamp in sorted(objects):
            T_co = objects[stamp]
            if not np.all(np.isfinite(T_co)):
                continue  # lost
            T_sc, ok, _ = interpolate_poses(cam_stamps, T_cams, np.array([stamp], np.int64), self._alignment())
            if not ok[0]:
                continue
            T_so = T_sc[0] @ T_co  # what the reconstruction's world frame step uses, at this frame
            seen = SimpleNamespace(scene_points=points, T_scene_cam=T_sc, obj=SimpleNamespace(vertices_obj=vertices))
            support, w0 = support_points(seen, T_so, self.world_config)
            T_world_scene, w1 = world_from_scene(T_sc[0], T_so[:3, 3], support, self.world_config)
            return WorldFrameFix(T_world_scene, int(stamp), list(w0) + list(w1))
        return None

    def perceive(self, stamp_ns: int, hands: Sequence[Any], side: str, T_world_scene: np.ndarray | None,
                 grasp_stamp_s: float | None, root_joint: Callable[[np.ndarray], np.ndarray],
                 hand_model: str | None = None) -> list[HandStateFrame]:
        """The states of hand-stage frame ``stamp_ns`` whose valid hands are ``hands``: the interpolated ones of the
        frames skipped since the previous perceived hand, then its own, in the frame ``frame_for`` names; [] when
        there is no hand of ``side``, the frame has a state already, or (``immediate_frames`` off) there is no
        world frame or camera pose yet. ``root_joint(betas)``: the hand model's rest wrist
        (``HandModel.root_joint``); ``hand_model``: its name (default: the estimate's). The states count as
        stated."""
        from reisom_core.types import STAGE_GRASPING, STAGE_INTERACTION

        stamp = int(stamp_ns)
        mine = [h for h in hands if h.side == side]
        if not mine:
            return []
        hand = max(mine, key=lambda h: h.confidence)
        T_sc = self._camera_pose(stamp)
        frame_id = self.frame_for(T_world_scene is not None, T_sc is not None)
        if frame_id is None:
            return []
        with self._lock:
            if stamp in self._stated:
                return []
        root = np.asarray(root_joint(np.asarray(hand.betas)), np.float64)
        pose, transl, joints = self._in_frame(hand, root, T_sc, T_world_scene)
        out: list[tuple[int, np.ndarray, np.ndarray, np.ndarray | None, bool]] = []
        with self._lock:
            last = self._last
            if last is not None and last.hand.side == side and last.T_scene_cam is not None and \
                    T_sc is not None and 0 < stamp - last.stamp_ns <= self.config.max_gap_s * 1e9:
                between = sorted(s for s in self._frames if last.stamp_ns < s < stamp and s not in self._stated)
                if between:  # both ends in this state's frame (the previous one may have been in the scene's)
                    p0, t0, j0 = self._in_frame(last.hand, last.root, last.T_scene_cam, T_world_scene)
                    p, t, j = interpolate_hands(last.stamp_ns / 1e9, p0, t0, j0, stamp / 1e9, pose, transl, joints,
                                                np.array(between) / 1e9)
                    out += [(s, p[k], t[k], None if j is None else j[k], False) for k, s in enumerate(between)]
            out.append((stamp, pose, transl, joints, True))
            self._last = _Perceived(stamp, hand, root, T_sc)
            self._stated.update(s for s, *_ in out)
        states = []
        for s, p, t, j, observed in out:
            grasped = grasp_stamp_s is not None and s / 1e9 > grasp_stamp_s
            states.append(HandStateFrame(s, side, str(hand_model or hand.hand_model), p, np.asarray(hand.betas), t,
                                         j, STAGE_INTERACTION if grasped else STAGE_GRASPING, observed, frame_id))
        return states

    def frame_for(self, world_known: bool, camera_pose_known: bool) -> str | None:
        """The frame a perceived state goes out in: ``world`` once the world frame is fixed, before that the scene
        stage's frame (``scene``: the first camera's), and the camera optical frame of its own stamp where no
        camera pose is in reach; None where the state waits (``immediate_frames`` off: world frame only)."""
        if world_known and camera_pose_known:
            return T.FRAME_WORLD
        if not self.config.immediate_frames:
            return None
        return T.FRAME_SCENE if camera_pose_known else T.FRAME_CAMERA

    @staticmethod
    def _in_frame(hand: Any, root: np.ndarray, T_scene_cam: np.ndarray | None, T_world_scene: np.ndarray | None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """A perceived hand in the frame ``frame_for`` picks: world, scene, or its camera's (identity)."""
        if T_scene_cam is None:
            T_frame_cam = np.eye(4)
        elif T_world_scene is None:
            T_frame_cam = T_scene_cam
        else:
            T_frame_cam = np.asarray(T_world_scene) @ T_scene_cam
        return perceived_in_world(hand.hand_pose, hand.transl_cam, hand.joints_cam, root, T_frame_cam)

    def mark_stated(self, stamps_ns: Sequence[int]) -> None:
        """Frames whose state went out otherwise (a window's or the final run's): not perceived again."""
        with self._lock:
            self._stated.update(int(s) for s in stamps_ns)

    def stated(self) -> set[int]:
        """The frames with a state out (a copy)."""
        with self._lock:
            return set(self._stated)

    def is_stated(self, stamp_ns: int) -> bool:
        with self._lock:
            return int(stamp_ns) in self._stated

    def drop_inputs(self, until_ns: int | None = None) -> None:
        """Forget the per-frame inputs (camera poses, object poses, hands) up to ``until_ns`` (None: all), as the
        run that took them does (frames after an end of sequence belong to the next stream)."""
        with self._lock:
            for by_stamp in (self._camera, self._objects, self._hands):
                for s in [s for s in by_stamp if until_ns is None or s <= until_ns]:
                    del by_stamp[s]

    def end_of_stream(self) -> None:
        """The stream ended (its final run): the next one starts without the previous perceived hand."""
        with self._lock:
            self._last = None

    # --- helpers -----------------------------------------------------------------------------------------------
    def _alignment(self) -> AlignmentConfig:
        return AlignmentConfig(max_gap_s=self.config.max_gap_s, hold_s=AlignmentConfig().hold_s)

    def _camera_pose(self, stamp: int) -> np.ndarray | None:
        """T_scene_cam at ``stamp`` from the camera poses within max_gap_s of it (interpolated, or held)."""
        with self._lock:
            near = sorted(s for s in self._camera if abs(s - stamp) <= self.config.max_gap_s * 1e9)
            T_near = [self._camera[s] for s in near]
        if not near:
            return None
        T_sc, ok, _ = interpolate_poses(np.array(near, np.int64), np.stack(T_near), np.array([stamp], np.int64),
                                        AlignmentConfig(max_gap_s=self.config.max_gap_s, hold_s=self.config.hold_s))
        return T_sc[0] if ok[0] else None


__all__ = ["HandStreamConfig", "LiveHandStream", "SideChoice", "WorldFrameFix"]
