"""The optimizer node: buffers per-frame perception by stamp and, when the sequence ends (the end-of-sequence
marker, a std_srvs/Trigger call on ``~/reconstruct``, or a full window of ``window_frames``), runs
``reisom_core.optim.reconstruct`` and publishes the trajectory (latched), per-frame hand states, the grasp event,
/tf, mesh markers and a RunReport.

Live (``offline`` false), the perception stages skip frames they cannot keep up with, so each stage covers other
frames: the run's timeline is the hand stage's frames, camera and object poses are interpolated onto it
(``reisom_core.perception.stage_alignment``), and the RunReport's details say each stage's coverage and the
latency from a frame's arrival to its hand state. With ``window_s`` > 0 the node also reconstructs a sliding
window every ``window_s`` seconds of stream (the window plus ``window_context_s`` of earlier frames, with the
lighter ``window_overrides``) and publishes the hand states of the window's new frames at once.

The buffered messages are assembled into a PerceptionSequence by reisom_core.io's bag reader (the same code the
offline path uses), so live topics and bags are validated identically.
"""

from __future__ import annotations

import json
import threading
import time
from typing import Any

import numpy as np

from reisom_core import topics as T
from reisom_core.errors import InputError, ReisomError
from reisom_core.io import convert, new_msg
from reisom_core.io.cdr import deserialize
from reisom_core.live import buffers

from reisom_nodes.node_base import ReisomNode, main_for
from reisom_nodes.recorder import header_stamp_ns

# Per-frame inputs (header stamp = image stamp) and once-per-sequence inputs of the optimizer.
PER_FRAME, ONCE = buffers.PER_FRAME, buffers.ONCE
INPUTS = PER_FRAME + ONCE + (T.END_OF_SEQUENCE,)
# Live: history of the per-frame result publishers (a run sends one state per frame in a burst).
LIVE_RESULT_DEPTH = 1000
# Live: hand-stage frames kept while their perceived states wait for the hand model to load (the newest; ~3 s).
MAX_PENDING_PERCEIVED = 100
# Window runs (live): a much lighter step budget than the final run (each window starts from the previous one's
# optimized hand, reisom_core.optim.window_carry), so a window's hand states come out quickly and the perception
# stages keep the cores (CPU of a 21-frame window of bags/sample.mcap: 1.0-1.6 s with 15 + 10 steps, 3.2-4.1 s
# with 40 + 20; the rest of a window is the fixed part: contacts, object trajectory, acceptance, assembly).
WINDOW_OVERRIDES = ("interaction.steps=15", "grasping.steps=10", "sdf_resolution=32", "sdf_hand_vertices=778")
TIMELINES = ("camera", "hand")
FINAL_RUNS = ("unrefined", "all")
OUTPUTS = (T.TF_STATIC, T.TF, T.MARKERS, T.HAND_STATE, T.GRASP_EVENT, T.HAND_TRAJECTORY, T.RUN_REPORT)


class OptimizerNode(ReisomNode):
    """Buffers perception, reconstructs at the end of a sequence, publishes the result."""

    INPUTS = INPUTS
    OUTPUTS = OUTPUTS

    def __init__(self, *, context=None, parameters=None, node_name: str = "reisom_optimizer") -> None:
        super().__init__(node_name, context=context, parameters=parameters)
        self.config_file = self.declare("config_file", "", "ReconstructConfig YAML (empty: the paper's defaults)")
        self.overrides = self.declare("overrides", [], "ReconstructConfig overrides, key.sub=value")
        self.hand_model_kind = self.declare("hand_model", "auto", "hand model: auto, mano or open")
        self.mano_dir = self.declare("mano_dir", "", "folder with MANO_RIGHT.pkl / MANO_LEFT.pkl (or $REISOM_MANO_DIR)")
        self.side = self.declare("side", "", "hand side to reconstruct: right, left, or empty = most often seen")
        self.window_frames = int(self.declare("window_frames", 0,
                                              "reconstruct every N buffered frames (0: only at the end of a "
                                              "sequence or on ~/reconstruct)"))
        self.idle_timeout_s = float(self.declare("eos_idle_timeout_s", 30.0,
                                                 "after the end-of-sequence marker, run with what arrived once no "
                                                 "input came for this long (missing frames are then reported)"))
        self.publish_markers = bool(self.declare("publish_markers", True, "publish hand/object mesh markers"))
        self.accept_partial = bool(self.declare(
            "accept_partial", False, f"when {T.SEQUENCE.name} announced the frames and some did not arrive: "
            "reconstruct the frames that did (flagged partial in the report) instead of failing"))
        self.window_s = float(self.declare("window_s", 0.0,
                                           "live: reconstruct a sliding window every this many seconds of stream "
                                           "and publish its new frames' hand states at once (0: off)"))
        self.window_context_s = float(self.declare("window_context_s", 0.5,
                                                   "live: earlier frames included in each window's reconstruction "
                                                   "(the grasp search sees the approach), s"))
        self.window_context_carried_s = float(self.declare(
            "window_context_carried_s", 0.2, "live: the earlier frames of a window once a grasp is carried over "
            "(they only join the window to the earlier optimization), s"))
        self.window_nice = int(self.declare("window_nice", 5,
                                            "live: window and final runs this much nicer than the node (0..19; the "
                                            "run worker's session, else their thread), so on a busy machine the "
                                            "perception stages, the hand stage above all, and the perceived states "
                                            "are served first"))
        if not 0 <= self.window_nice <= 19:
            raise InputError(f"{node_name}: window_nice must be 0..19, got {self.window_nice}")
        self.window_threads = int(self.declare(
            "window_threads", 1, "live: torch's threads for a window's reconstruction (0: the process's default, "
            "one per core). 1: the optimization stages run on one thread anyway (ReconstructConfig.num_threads) and "
            "on the rest a second thread cost a window more CPU than it saved (its spin-wait; docs/live.md) while "
            "the hand stage needs the other core"))
        if self.window_threads < 0:
            raise InputError(f"{node_name}: window_threads must be >= 0, got {self.window_threads}")
        self.use_run_worker = bool(self.declare(
            "run_worker", True, "live: reconstruct windows and the final run in a worker process "
            "(reisom_core.live.run_worker: they neither hold this node's interpreter, where the perceived states "
            "are published, nor run at its priority); false: in a thread of this node"))
        self.window_max_s = float(self.declare(
            "window_max_s", 1.0, "live: a window run takes at most this much of the newest stream no run published "
            "yet (when runs cannot keep up with the stream, older frames wait for the final run instead of making "
            "every later window longer: the latency after a window closes stays bounded), s"))
        self.final_run = self.declare(
            "final_run", "unrefined", "live: what the run at the end of the stream (or on ~/reconstruct) "
            "reconstructs once windows ran: unrefined (only the frames no window refined, with the full budget and "
            "what the windows found; the trajectory keeps the windows' frames as they published them) or all (the "
            "whole stream from scratch)")
        if self.final_run not in FINAL_RUNS:
            raise InputError(f"{node_name}: final_run must be one of {', '.join(FINAL_RUNS)}, got {self.final_run!r}")
        self.window_overrides = self.declare("window_overrides", list(WINDOW_OVERRIDES),
                                             "ReconstructConfig overrides of window runs (lighter than the final "
                                             "run: bounded latency), key.sub=value")
        self.timeline = self.declare("timeline", "camera",
                                     "live: the reconstruction's frames: camera (every camera frame from the hand "
                                     "stage's first to its newest; frames it skipped are completed like frames "
                                     "without a hand) or hand (only the frames the hand stage processed)")
        if self.timeline not in TIMELINES:
            raise InputError(f"{node_name}: timeline must be one of {', '.join(TIMELINES)}, got {self.timeline!r}")
        self.perceived_states = bool(self.declare(
            "perceived_states", True, f"live: publish each hand-stage frame's perceived hand on {T.HAND_STATE.name} "
            "at once (observed, unrefined; header.frame_id says its frame), then the window's refined state of the "
            "same stamp (world)"))
        self.perceived_before_world = bool(self.declare(
            "perceived_before_world", True, "live: before the world frame is fixed (it waits for the object model "
            "and pose), publish perceived hands in the scene stage's frame (scene), or in the camera optical frame "
            "where no camera pose is in reach; false: from the world frame on only"))
        self.exit_after_run = bool(self.declare("exit_after_run", False,
                                                "end the node after one run (set by reisom reconstruct); its "
                                                "exit code then says whether the run failed"))
        from reisom_core.configio import load_yaml
        from reisom_core.optim import ReconstructConfig

        self.config = load_yaml(ReconstructConfig, self.config_file or None, list(self.overrides))
        self.window_config = load_yaml(ReconstructConfig, self.config_file or None,
                                       list(self.overrides) + list(self.window_overrides))
        from reisom_core.perception.stage_alignment import AlignmentConfig

        self.alignment = AlignmentConfig()
        from reisom_core.live import HandStreamConfig, LiveHandStream

        # the perceived hands: camera poses interpolated, or held from the scene stage's newest frame up to max_gap
        self.stream = LiveHandStream(HandStreamConfig(max_gap_s=self.alignment.max_gap_s,
                                                      hold_s=self.alignment.max_gap_s,
                                                      immediate_frames=self.perceived_before_world),
                                     self.config.world, side=self.side or None)
        from reisom_core.optim.window_carry import WindowCarry

        self._carry = WindowCarry()  # what each live window hands to the next (grasp, world frame, hand)
        self._refined_ns: set[int] = set()  # frames whose window-refined state went out
        from reisom_core.live.refined import RefinedFrames

        self._refined_rows = RefinedFrames()  # their rows, which the final run keeps (final_run: unrefined)
        self._hand_side: str | None = None  # the side the windows reconstruct (perceived states follow it)
        self._perceived = 0  # perceived (and interpolated) hand states published
        self._side_choice = None  # the side the perceived states follow, and why (LiveHandStream.choose_side)
        self._pending_perceived: list[tuple[int, list]] = []  # hand-stage frames whose states wait (hand model)
        self._loading_models: set[str] = set()  # hand models being loaded for the perceived states
        self._refined: list[tuple[int, float, float]] = []  # (stamp, s after its window closed, s from arrival)
        from reisom_core.live.windows import WindowSchedule

        self._windows = WindowSchedule(self.window_s)  # when windows close (the latency after a window closes)
        self._window_runs: list[dict[str, Any]] = []  # per window run: frames, new frames, seconds (live details)
        self._window_failures: list[dict[str, Any]] = []  # windows that failed unexpectedly (a bug; live details)
        from reisom_core.live.latency import LatencyLedger

        self._ledger = LatencyLedger()  # where the latency after a window closes goes (live details)
        self._final_only: list[float] = []  # frames only the final run reached: s from the stream's end
        self._eos_at: float | None = None  # monotonic time the end-of-sequence marker arrived (live)
        self._arrival: dict[int, float] = {}  # frame stamp -> monotonic time its first input arrived (live)
        self._mask_stamps: set[int] = set()  # frames the mask stage processed (live coverage)
        self._hand_seen_ns: set[int] = set()  # hand-stage frames with a hand (live windows wait for one)
        self._pose_valid_ns: set[int] = set()  # object pose frames with a pose, not lost (live windows need one)
        self._published_ns = -1  # newest frame whose hand state went out (live windows)
        self._last_window_wall = time.monotonic()
        self._last_hand_at = -float("inf")  # monotonic time the newest hand-stage frame arrived
        self._latencies: list[tuple[int, float]] = []  # (stamp, s from its arrival to its first hand state)
        self._lock = threading.Lock()
        self._per_frame: dict[str, dict[int, bytes]] = {t.name: {} for t in PER_FRAME}
        self._once: dict[str, tuple[int, bytes]] = {}
        self._eos_stamp: int | None = None
        self._expected: list[int] | None = None  # frame stamps the player announced (offline runs)
        self._partial: dict[str, Any] | None = None  # what an accepted partial run lacks
        self._last_input = time.monotonic()
        self._running = False
        self._worker: threading.Thread | None = None
        self._hand_models: dict[str, Any] = {}
        self._model_lock = threading.Lock()
        self.runs = 0
        self.last_result = None
        self.obj = None  # the last run's sequence object (its mesh: the markers)
        self._run_worker = None
        if not self.offline and self.use_run_worker:
            from reisom_core.live.run_worker import RunWorker

            from reisom_core.live.buffers import HandModelSpec
            from reisom_core.live.run_worker import WarmUp

            self._run_worker = RunWorker(nice=self.window_nice, name=f"{node_name} run worker")
            self.get_logger().info(f"run worker started (pid {self._run_worker.pid}, {self.window_nice} nicer): "
                                   "windows and the final run are reconstructed there")
            warm = WarmUp(HandModelSpec(self.hand_model_kind, self.mano_dir or None, self.config.dtype),
                          (self.side,) if self.side else ("right", "left"))
            threading.Thread(target=self._warm_up_worker, args=(warm,), daemon=True).start()

        self.pubs = {t.name: self.raw_publisher(t) for t in OUTPUTS}
        self.stage_status = None
        if not self.offline:
            from reisom_nodes.stage_status import StatusPublisher

            self.stage_status = StatusPublisher(self)
        if not self.offline:  # a run publishes a state per frame at once: keep them all for the live subscribers
            from reisom_nodes.node_base import RawPublisher, qos_for

            for t in (T.HAND_STATE, T.TF):
                self.pubs[t.name] = RawPublisher(self, t.name, t.msgtype, qos_for(t.qos, depth=LIVE_RESULT_DEPTH))
        for topic in PER_FRAME + ONCE:
            callback = (lambda raw, name=topic.name: self._on_input(name, raw))
            if self.offline or topic in ONCE:
                self.raw_subscription(topic, callback)
            else:  # live: a deep reader queue, so frames wait while a window's thread holds the interpreter
                from reisom_nodes.node_base import qos_for, rclpy_type

                self.create_subscription(rclpy_type(topic.msgtype), topic.name,
                                         self.guarded(callback, f"topic {topic.name}"),
                                         qos_for(topic.qos, depth=LIVE_RESULT_DEPTH), raw=True)
        if not self.offline:
            self.raw_subscription(T.OBJECT_MASK, self._on_mask)
        self.msg_subscription(T.END_OF_SEQUENCE, self._on_end_of_sequence)
        self.msg_subscription(T.SEQUENCE, self._on_sequence)
        from std_srvs.srv import Trigger

        self.create_service(Trigger, "~/reconstruct", self._on_trigger)
        self.create_timer(0.1, self.guarded(self._check_ready, "end-of-sequence check"))
        if not self.offline:  # the hand models ready before the first frame (perceived states at once): both sides
            # without a side (the first detections' label may be either; a model loading holds the states up)
            sides = [self.side] if self.side else ["right", "left"]
            self._loading_models.update(sides)
            threading.Thread(target=self.guarded(lambda: [self._hand_model(s) for s in sides], "hand model"),
                             daemon=True).start()

    # --- buffering --------------------------------------------------------------------------------------------
    def _on_input(self, topic: str, raw: bytes) -> None:
        raw = bytes(raw)
        typename = T.by_name(topic).msgtype
        if topic == T.TF.name and not self._is_scene_camera_tf(raw):
            return  # our own world -> object transforms, or other trees
        stamp = header_stamp_ns(raw, typename)
        if stamp is None:
            raise InputError(f"{topic}: message without a header stamp")
        valid_pose = topic == T.OBJECT_POSE.name and not self.offline and bool(np.isfinite(convert.pose_stamped_to_T(
            deserialize(raw, T.OBJECT_POSE.msgtype), T.OBJECT_POSE.name)).all())  # NaN: lost
        with self._lock:
            self._last_input = time.monotonic()
            if valid_pose:
                self._pose_valid_ns.add(stamp)
            if topic == T.HAND_ESTIMATES.name:
                self._last_hand_at = self._last_input
            if topic in self._per_frame:
                self._per_frame[topic][stamp] = raw
                n = len(self._per_frame[T.HAND_ESTIMATES.name])
                self._arrival.setdefault(stamp, self._last_input)  # its first message (camera_info, live)
            else:
                self._once[topic] = (stamp, raw)
                n = 0
        if self.perceived_states and not self.offline:
            self._decode_for_stream(topic, stamp, raw)
            if topic == T.HAND_ESTIMATES.name:
                self._publish_perceived(stamp, raw)
        if self.window_frames and n >= self.window_frames and not self._running:
            self._start_run("window")
        if self.window_s > 0 and not self.offline and topic == T.HAND_ESTIMATES.name:
            self._maybe_close_window(stamp)

    def _decode_for_stream(self, topic: str, stamp: int, raw: bytes) -> None:
        """Live: what the hand stream needs of an input, decoded once as it arrives."""
        if topic in self._per_frame:
            self.stream.add_frame(stamp)
        if topic == T.TF.name:
            self.stream.add_camera_pose(stamp, buffers.scene_cam(raw))
        elif topic == T.OBJECT_POSE.name:
            self.stream.add_object_pose(stamp, convert.pose_stamped_to_T(
                deserialize(raw, T.OBJECT_POSE.msgtype), T.OBJECT_POSE.name))
        elif topic == T.SCENE_CLOUD.name:
            points, _ = convert.cloud_to_points(deserialize(raw, T.SCENE_CLOUD.msgtype), T.SCENE_CLOUD.name)
            self.stream.set_scene_points(points)
        elif topic == T.OBJECT_MODEL.name:
            mesh = convert.msg_to_object_model(deserialize(raw, T.OBJECT_MODEL.msgtype), T.OBJECT_MODEL.name)
            self.stream.set_object_vertices(mesh.vertices_obj)

    def _publish_perceived(self, stamp: int, raw: bytes) -> None:
        """The hand stage's hand of one frame on /reisom/hand/state at once (reisom_core.live.LiveHandStream: the
        side, the frame, the interpolated states of the frames the hand stage skipped, the stage labels); a
        window refines each of them later."""
        hands = self.stream.add_hands(stamp, convert.msg_to_hand_estimates(
            deserialize(raw, T.HAND_ESTIMATES.msgtype), T.HAND_ESTIMATES.name))
        if hands:
            with self._lock:
                self._hand_seen_ns.add(stamp)  # a window runs once it has a frame with a hand (window_span)
        self._pending_perceived.append((stamp, hands))
        del self._pending_perceived[:-MAX_PENDING_PERCEIVED]
        self._flush_perceived()

    def _flush_perceived(self) -> None:
        """Publish the hand-stage frames waiting for their states, in order (the executor's thread: the hand
        callback, and the timer for those that waited for the hand model to load)."""
        import numpy as np
        import torch

        while self._pending_perceived:
            stamp, hands = self._pending_perceived[0]
            choice = self.stream.choose_side(self._hand_side)
            previous, self._side_choice = self._side_choice, choice
            if choice.side is not None and (previous is None or (previous.side, previous.basis) !=
                                            (choice.side, choice.basis)):
                self.get_logger().info(f"perceived hand states: {choice.reason}")
            side = choice.side
            if side is not None and any(h.side == side for h in hands):
                if self._carry.T_world_scene is None:
                    self._early_world_frame()
                if self._carry.T_world_scene is None and not self.perceived_before_world:
                    del self._pending_perceived[0]
                    continue
                model = self._hand_models.get(side)
                if model is None:  # loading it here would hold up this callback (and drop the input meanwhile)
                    if side not in self._loading_models:
                        self._loading_models.add(side)
                        threading.Thread(target=self.guarded(lambda: self._hand_model(side), "hand model"),
                                         daemon=True).start()
                    return  # the frame waits for it (the timer publishes it then)
                carry = self._carry

                def root_joint(betas: np.ndarray, model=model) -> np.ndarray:
                    return model.root_joint(torch.as_tensor(betas, dtype=model.v_template.dtype)).detach() \
                        .double().numpy()

                states = self.stream.perceive(stamp, hands, side, carry.T_world_scene, carry.grasp_stamp_s,
                                              root_joint, getattr(model, "name", None))
                for st in states:
                    self.pubs[T.HAND_STATE.name].publish_msg(convert.hand_state_frame_to_msg(st))
                now = time.monotonic()
                with self._lock:
                    for st in states:
                        self._perceived += 1
                        if st.stamp_ns in self._arrival:
                            self._latencies.append((st.stamp_ns, now - self._arrival[st.stamp_ns]))
            del self._pending_perceived[0]

    def _early_world_frame(self) -> None:
        """The stream's world frame as soon as the object has a pose (LiveHandStream.world_frame), so perceived
        states need not wait for the first window; every window and the final run then use it."""
        fix = self.stream.world_frame()
        if fix is None:
            return
        self._carry.T_world_scene = fix.T_world_scene
        # the states published in the scene frame so far, and the windows' in world, in one tree from now on
        self.pubs[T.TF_STATIC.name].publish_msg(convert.T_to_tf_message(fix.T_world_scene, fix.stamp_ns,
                                                                        T.FRAME_WORLD, T.FRAME_SCENE))
        self.get_logger().info(f"world frame fixed at the object's first pose ({fix.stamp_ns} ns)"
                               + (f": {'; '.join(fix.warnings)}" if fix.warnings else ""))

    def _on_mask(self, raw: bytes) -> None:
        stamp = header_stamp_ns(bytes(raw), T.OBJECT_MASK.msgtype)
        if stamp is not None:
            with self._lock:
                self._mask_stamps.add(stamp)

    def _window_due(self) -> None:
        """A window that closed while a run was in progress runs now (it takes the frames no run published; also
        after the end of the stream: the final run then waits for it); a window also closes on the wall clock
        when no hand-stage frame came for ``window_s`` while hand frames wait unpublished (the stream stopped, or
        a stage or the object model came late)."""
        now = time.monotonic()
        with self._lock:
            hands = self._per_frame[T.HAND_ESTIMATES.name]
            newest = max(hands, default=-1)
            inputs = T.OBJECT_MODEL.name in self._once and bool(self._per_frame[T.OBJECT_POSE.name]) and \
                bool(self._per_frame[T.TF.name])
            pending, closed_end = self._windows.pending, self._windows.closed_end_ns
            stalled = newest > self._published_ns and inputs and self._eos_stamp is None and \
                min(now - self._last_window_wall, now - self._last_hand_at) >= self.window_s
        if pending:
            self._start_run("window", window_end=closed_end)
        elif stalled:
            self._start_run("window", window_end=newest)

    def _maybe_close_window(self, stamp: int) -> None:
        """A hand-stage frame closes the window it passes the end of (reisom_core.live.windows); its run starts
        at once, or as soon as the run in progress ends (the timer: ``_window_due``)."""
        with self._lock:
            if self._eos_stamp is not None:
                return
            closed = self._windows.on_hand_frame(stamp, time.monotonic())
            running = self._running
        if closed is not None and not running:
            self._start_run("window", window_end=closed)

    def _is_scene_camera_tf(self, raw: bytes) -> bool:
        msg = deserialize(raw, T.TF.msgtype, where=f"topic {T.TF.name}")
        return any(tf.parent == T.FRAME_SCENE and tf.child == T.FRAME_CAMERA
                   for tf in convert.tf_message_to_transforms(msg, T.TF.name))

    def _on_end_of_sequence(self, msg: Any) -> None:
        with self._lock:
            self._eos_stamp = convert.stamp_to_ns(msg.stamp)
            self._last_input = self._eos_at = time.monotonic()
        self.get_logger().info(f"end of sequence at {self._eos_stamp} ns; waiting for every stage to catch up")

    def _on_sequence(self, msg: Any) -> None:
        details = json.loads(msg.details_json or "{}")
        stamps = details.get("stamps_ns")
        if not isinstance(stamps, list) or len(stamps) != int(msg.num_frames):
            raise InputError(f"{T.SEQUENCE.name}: announcement of {msg.num_frames} frames without their stamps")
        with self._lock:
            self._expected = sorted(int(s) for s in stamps)
        self.get_logger().info(f"sequence announced: {len(stamps)} frames")

    def _missing_frames(self) -> dict[str, list[int]]:
        """Announced frames not received yet, per per-frame input topic (caller holds the lock)."""
        assert self._expected is not None
        out = {}
        for name, by_stamp in self._per_frame.items():
            lacking = [s for s in self._expected if s not in by_stamp]
            if lacking:
                out[name] = lacking
        return out

    def _describe_missing(self, missing: dict[str, list[int]]) -> str:
        index = {s: i for i, s in enumerate(self._expected or [])}
        parts = []
        for topic, stamps in missing.items():
            frames = ", ".join(f"{index.get(s, '?')} ({s / 1e9:.3f} s)" for s in stamps[:8])
            more = f" and {len(stamps) - 8} more" if len(stamps) > 8 else ""
            parts.append(f"{topic} lacks {len(stamps)} of {len(self._expected or [])} frames: {frames}{more}")
        return "; ".join(parts)

    def _missing_for_eos(self) -> list[str]:
        assert self._eos_stamp is not None
        missing = [name for name, by_stamp in self._per_frame.items()
                   if not by_stamp or max(by_stamp) < self._eos_stamp]
        if T.OBJECT_MODEL.name not in self._once:
            missing.append(T.OBJECT_MODEL.name)
        return missing

    def _check_ready(self) -> None:
        if self._pending_perceived:  # perceived states that waited for the hand model
            self._flush_perceived()
        if self._running:
            return
        if self.window_s > 0 and not self.offline:
            self._window_due()
        with self._lock:
            if self._eos_stamp is None:
                return
            missing = self._missing_for_eos()
            frames_missing = self._missing_frames() if self._expected is not None else {}
            idle = time.monotonic() - self._last_input
        if not missing and not frames_missing:
            self._start_run("end of sequence")
        elif idle > self.idle_timeout_s:
            if self._expected is not None:
                what = self._describe_missing(frames_missing) or f"missing {', '.join(missing)}"
                if not self.accept_partial:
                    message = (f"incomplete input: no input for {idle:.0f} s after the end of the sequence and "
                               f"{what}; the stage publishing it stalled or dropped frames (see its log). Rerun, "
                               "or accept a partial reconstruction (reisom reconstruct --accept-partial)")
                    with self._lock:
                        self._eos_stamp = None
                    self._report("error", message, len(self._expected), self._expected[-1], {})
                    if self.exit_after_run:
                        self.fail(message)
                    else:
                        self.get_logger().error(message)
                    return
                self._partial = {"frames_announced": len(self._expected), "missing": {
                    t: [self._expected.index(s) for s in v] for t, v in frames_missing.items()},
                    "description": what}
                self.get_logger().warning(f"accepting a partial reconstruction: {what}")
                self._start_run("end of sequence (accepted partial)")
                return
            self.get_logger().warning(f"no input for {idle:.0f} s after the end of the sequence; still missing "
                                      f"the last frames of {', '.join(missing)}: running with what arrived")
            self._start_run("end of sequence (incomplete)")

    def _on_trigger(self, request: Any, response: Any) -> Any:
        if self._running:
            response.success, response.message = False, "a reconstruction is already running"
            return response
        with self._lock:
            frames = len(self._per_frame[T.HAND_ESTIMATES.name])
        if frames == 0:
            response.success, response.message = False, f"no frames buffered (nothing on {T.HAND_ESTIMATES.name})"
            return response
        self._start_run("service call")
        response.success, response.message = True, f"reconstructing {frames} buffered frames"
        return response

    # --- a run ------------------------------------------------------------------------------------------------
    def _start_run(self, why: str, window_end: int | None = None) -> None:
        with self._lock:
            if self._running:
                return
            self._running = True
            per_frame = {k: dict(v) for k, v in self._per_frame.items()}
            once = dict(self._once)
            if window_end is not None:  # a live window: its frames and the context before them; keep buffering
                from reisom_core.live.windows import window_span_or_wait

                context_s = self.window_context_s if self._carry.grasp_stamp_s is None else \
                    min(self.window_context_s, self.window_context_carried_s)
                # every unpublished frame (at most window_max_s of the newest: older ones wait for the final
                # run) as far as the object pose stage reached, once the hand stage saw a hand in them; and the
                # context before them. Not yet: the window stays pending (the timer asks again)
                span = window_span_or_wait(window_end, self._published_ns, self.window_s, self.window_max_s,
                                           sorted(self._pose_valid_ns), self.alignment.hold_s,
                                           sorted(self._hand_seen_ns) if self.perceived_states else None)
                if T.OBJECT_MODEL.name not in once:
                    span = "object_model"
                if isinstance(span, str):  # what it waits for (reisom_core.live.latency)
                    self._ledger.blocked(span, time.monotonic())
                    self._running = False
                    return
                self._ledger.unblocked(time.monotonic())
                new_from, last = span
                start = new_from - int(context_s * 1e9)
                # the camera and object poses in reach of its frames too (held or interpolated onto them)
                reach = {T.TF.name: int(self.alignment.max_gap_s * 1e9),
                         T.OBJECT_POSE.name: int(self.alignment.max_gap_s * 1e9)}
                per_frame = {k: {s: r for s, r in v.items() if start - reach.get(k, 0) <= s <= last + reach.get(k, 0)}
                             for k, v in per_frame.items()}
                self._windows.started(window_end)
                self._worker = threading.Thread(target=self._run_window, args=(per_frame, once, last),
                                                name="reisom_optimizer_window", daemon=True)
                self._worker.start()
                return
            eos = self._eos_stamp
            self._eos_stamp = None
            if self.window_frames and why == "window":
                for by_stamp in self._per_frame.values():
                    by_stamp.clear()
                self.stream.drop_inputs()
        if eos is not None:  # frames after the marker belong to the next sequence
            per_frame = {k: {s: r for s, r in v.items() if s <= eos} for k, v in per_frame.items()}
            with self._lock:
                for k, by_stamp in self._per_frame.items():
                    for s in [s for s in by_stamp if s <= eos]:
                        del by_stamp[s]
                self.stream.drop_inputs(eos)
        self.get_logger().info(f"reconstructing ({why}): {len(per_frame[T.HAND_ESTIMATES.name])} frames")
        self._worker = threading.Thread(target=self._run, args=(per_frame, once, eos), name="reisom_optimizer_run",
                                        daemon=True)
        self._worker.start()

    def _run_window(self, per_frame: dict[str, dict[int, bytes]], once: dict[str, tuple[int, bytes]],
                    window_end: int) -> None:
        """One live window: reconstruct, publish the hand states (and object /tf) of frames not published yet."""
        started = time.monotonic()
        self._last_window_wall = started
        if self.window_nice > 0 and self._run_worker is None:
            failed = nicer_this_thread(self.window_nice)
            if failed:
                self.get_logger().warning(f"window thread not made nicer: {failed}")
        try:
            if T.OBJECT_MODEL.name not in once or not per_frame[T.HAND_ESTIMATES.name]:
                return  # nothing to reconstruct yet (no model, no hand frames): the next window tries again
            # the side: configured; else, once the object had a pose, the hand that came near it over the stream
            # so far (the perceived states' choice); else the window's own: its few frames alone may hold one
            # mislabelled detection (bench: a "left" hand at 1 s; the right one manipulating)
            choice = self._side_choice
            side = self.side or (choice.side if choice is not None and choice.basis == "manipulating" else None)
            result, details = self._reconstruct(per_frame, once, self.window_config, carry=self._carry, side=side,
                                                label=f"window up to {window_end} ns",
                                                threads=self.window_threads or None)
            self._carry = result.carry
            self._hand_side = result.hand.side
            from reisom_core.live.latency import RunPhases

            job = details.get("job", {})
            new = self._publish_states(result, started, RunPhases(
                start=started, end=started, worker_queue=job.get("queue_s", 0.0), prepare=job.get("prepare_s", 0.0),
                optimize=job.get("optimize_s", 0.0), cpu_s=job.get("cpu_s")))
            wall = time.monotonic() - started
            with self._lock:
                self._window_runs.append({"end_ns": int(window_end), "frames": int(result.num_frames),
                                          "new_frames": new, "wall_s": round(wall, 3),
                                          "reconstruct_s": round(float(details["timings_s"].get("total_s", 0)), 3),
                                          "cpu_s": round(float(job.get("cpu_s", 0.0)), 3)})
            self._publish_status(per_frame, result)
            self.get_logger().info(f"window up to {window_end} ns: {result.num_frames} frames ({new} new) in "
                                   f"{wall:.2f} s (reconstruct() {job.get('optimize_s', 0.0):.2f} s, the job's "
                                   f"CPU {job.get('cpu_s', 0.0):.2f} s, {job.get('modules_imported', 0):.0f} "
                                   "modules imported; "
                                   + ", ".join(f"{k} {v:.2f}" for k, v in details["timings_s"].items()
                                               if k != "total_s") + ")")
        except ReisomError as exc:
            self.get_logger().warning(f"window up to {window_end} ns not reconstructed: {exc}")
        except Exception as exc:  # a bug: its traceback in the log and the report; the stream goes on
            import traceback

            # one window's failure does not end the live optimizer (and the whole live graph's output with it):
            # its frames stay unrefined, so the final run reconstructs them; the final run's own failure still
            # ends the node
            self.get_logger().error(f"window up to {window_end} ns failed unexpectedly (its frames are left to "
                                    f"the final run):\n{traceback.format_exc()}")
            with self._lock:
                self._window_failures.append({"end_ns": int(window_end),
                                              "error": f"{type(exc).__name__}: {exc}".splitlines()[0][:300]})
        finally:
            self._running = False

    def _publish_states(self, result, started: float, phases=None) -> int:
        """Hand states and world -> object /tf of the result's frames no window refined yet (a window run that
        started at ``started``; ``phases``: its reisom_core.live.latency.RunPhases so far, for the ledger); how
        many."""
        from reisom_core.io.result_bag import result_messages

        publishing = time.monotonic()
        stamps = [convert.seconds_to_ns(s) for s in result.stamps_s]
        with self._lock:
            new = {s for s in stamps if s not in self._refined_ns}
        for topic, msg, stamp in result_messages(result):
            if topic.name in (T.HAND_STATE.name, T.TF.name) and stamp in new:
                self.pubs[topic.name].publish_msg(msg)
        with self._lock:
            self._refined_rows.add(result, new)
        now = time.monotonic()
        with self._lock:
            closes = []
            for stamp in sorted(new):
                if stamp in self._arrival:
                    closes.append(self._windows.close_of(stamp, started))
                    after = now - closes[-1]
                    self._refined.append((stamp, after, now - self._arrival[stamp]))
                    if not self.stream.is_stated(stamp):
                        self._latencies.append((stamp, now - self._arrival[stamp]))
                self.stream.mark_stated([stamp])
            self._refined_ns |= new
            self._published_ns = max([self._published_ns, *stamps])
            if phases is not None:
                phases.publish, phases.end = now - publishing, now
                self._ledger.ran(phases, closes)
        return len(new)

    def _live_details(self, per_frame: dict[str, dict[int, bytes]], sequence_ns: list[int]) -> dict[str, Any]:
        """Coverage per stage (of the run's camera frames) and latency figures of a live run (JSON-ready)."""
        import numpy as np

        from reisom_core.perception.stage_alignment import coverage

        frames = sorted(per_frame[T.CAMERA_INFO.name]) or sequence_ns
        first, last = frames[0], frames[-1]
        with self._lock:
            stages = {"hand": list(per_frame[T.HAND_ESTIMATES.name]), "scene": list(per_frame[T.TF.name]),
                      "pose": list(per_frame[T.OBJECT_POSE.name]),
                      "mask": sorted(s for s in self._mask_stamps if first <= s <= last)}
            lat = [a for s, a in self._latencies if first <= s <= last]
            refined = [(b, c) for s, b, c in self._refined if first <= s <= last]
            perceived = len(self.stream.stated() & set(stages["hand"]))
            runs = [r for r in self._window_runs if first <= r["end_ns"] <= last]
            final_only = list(self._final_only)
        gap = self.alignment.max_gap_s
        out: dict[str, Any] = {"coverage": {k: coverage(frames, v, gap) for k, v in stages.items()},
                               "reconstruction_coverage": coverage(frames, sequence_ns, gap),
                               "windows": self._carry.windows, "frames_stated_before_final": perceived,
                               "perceived_states": self._perceived}
        if self._side_choice is not None:  # the side the perceived states followed last, and why
            out["perceived_side"] = {"side": self._side_choice.side, "basis": self._side_choice.basis,
                                     "reason": self._side_choice.reason}

        def stats(values) -> dict[str, float]:
            arr = np.asarray(values, dtype=np.float64)
            return {"count": int(arr.size), "median": float(np.median(arr)), "p95": float(np.percentile(arr, 95)),
                    "max": float(arr.max())}

        if lat:
            out["latency_s"] = stats(lat)  # a frame's arrival -> its first hand state (perceived or refined)
        if refined:
            # per frame a window refined: its window closed (a hand-stage frame at or past the window's end
            # arrived) -> its refined state went out; and its arrival -> its refined state
            out["latency_after_window_s"] = stats([b for b, _ in refined])
            out["refined_latency_s"] = stats([c for _, c in refined])
        with self._lock:
            parts = self._ledger.summary()
            failures = list(self._window_failures)
        if failures:  # windows that failed unexpectedly (a bug, its traceback in the log): the final run did them
            out["window_failures"] = {"count": len(failures), "first": failures[0], "last": failures[-1]}
        if parts:  # where the latency after a window closes went (reisom_core.live.latency)
            out["latency_after_window_parts"] = parts
        if runs:  # what the windows cost: frames per run and wall time (close of the run's window excluded)
            out["window_runs"] = {"count": len(runs), "frames": stats([r["frames"] for r in runs]),
                                  "new_frames": stats([r["new_frames"] for r in runs]),
                                  "wall_s": stats([r["wall_s"] for r in runs]),
                                  "reconstruct_s": stats([r["reconstruct_s"] for r in runs])}
        out["frames_refined_by_windows"] = len(refined)
        if final_only:  # frames no window reached: first refined by the final run, s after the stream's end
            out["final_only"] = {"frames": len(final_only), "after_stream_end_s": stats(final_only)}
        return out

    def _run(self, per_frame: dict[str, dict[int, bytes]], once: dict[str, tuple[int, bytes]],
             eos: int | None) -> None:
        last_stamp = eos or max(per_frame[T.HAND_ESTIMATES.name], default=0)
        n = len(per_frame[T.HAND_ESTIMATES.name])
        try:
            if self._partial is not None:  # an accepted partial run: the frames every per-frame topic has
                common = set.intersection(*(set(v) for v in per_frame.values()))
                per_frame = {k: {s: r for s, r in v.items() if s in common} for k, v in per_frame.items()}
                n = len(common)
            world = None
            if not self.offline and self._carry.T_world_scene is not None:
                from reisom_core.optim.window_carry import WindowCarry

                # from scratch (grasp searched again, full budget), in the world frame the stream's states are in
                world = WindowCarry(T_world_scene=self._carry.T_world_scene)
            # after the stream's end nothing of the graph is left to yield to: the run worker's priority back to 0
            nice = 0 if eos is not None else None
            done = None
            if not self.offline and self.final_run == "unrefined" and len(self._refined_rows):
                try:
                    done = self._final_unrefined(per_frame, once, nice)
                except ReisomError as exc:  # e.g. a segment without a hand: the whole stream from scratch
                    self.get_logger().warning(f"final run on the frames no window refined failed ({exc}); "
                                              "reconstructing the whole stream instead")
            result, details = done if done is not None else \
                self._reconstruct(per_frame, once, carry=world, label="final run", nice=nice)
            if self._partial is not None:  # an accepted partial run says so in its report (-> summary.json)
                details["completeness"] = dict(self._partial, accepted_partial=True)
                details["warnings"] = list(details.get("warnings", [])) + [
                    f"partial reconstruction (accepted): {self._partial['description']}"]
                self._partial = None
            details["published"] = self._publish_result(result)  # per topic: checked against the recording
            if not self.offline:
                self._publish_states_latency(result)
                details["live"] = self._live_details(per_frame, [convert.seconds_to_ns(s) for s in result.stamps_s])
                self._publish_status(per_frame, result, details["live"])
            self.last_result = result
            if eos is not None:  # the next stream starts over
                from reisom_core.optim.window_carry import WindowCarry

                from reisom_core.live.windows import WindowSchedule

                self._carry, self._hand_side = WindowCarry(), None
                with self._lock:
                    self._refined_rows.clear()
                self._windows = WindowSchedule(self.window_s)
                self.stream.end_of_stream()
            self._report("ok", "", result.num_frames, last_stamp, details)
            self.get_logger().info(f"published the reconstruction of {result.num_frames} frames "
                                   f"(grasp frame {result.grasp_frame})")
            if self.exit_after_run:
                self.done.set()
        except ReisomError as exc:
            self._report("error", str(exc), n, last_stamp, {})
            if self.exit_after_run:
                self.fail(f"reconstruction failed: {exc}")
            else:
                self.get_logger().error(f"reconstruction failed: {exc}")
        except Exception as exc:  # a bug: report it, keep the traceback in the log
            import traceback

            self._report("error", f"unexpected {type(exc).__name__}: {exc}", n, last_stamp, {})
            self.fail(f"reconstruction failed unexpectedly:\n{traceback.format_exc()}")
        finally:
            self.runs += 1
            self._running = False

    def _final_unrefined(self, per_frame: dict[str, dict[int, bytes]], once: dict[str, tuple[int, bytes]],
                         nice: int | None) -> tuple[Any, dict[str, Any]]:
        """The final run of ``final_run: unrefined``: each run of frames no window refined (with context on both
        sides; runs closer than ``window_max_s`` are one) reconstructed with the full budget and the windows'
        carry, merged with the windows' rows (reisom_core.live.refined). Returns (result, details)."""
        from reisom_core.live.refined import merge_refined, unrefined_segments

        hands = per_frame[T.HAND_ESTIMATES.name]
        if not hands:
            raise InputError(f"no frames on {T.HAND_ESTIMATES.name}")
        lo, hi = min(hands), max(hands)
        frames = sorted(hands) if self.timeline == "hand" else \
            sorted(s for s in per_frame[T.CAMERA_INFO.name] if lo <= s <= hi)
        with self._lock:
            refined = self._refined_rows
            segments = unrefined_segments(frames, refined, int(self.window_max_s * 1e9))
        context = int(max(self.window_context_s, self.alignment.max_gap_s) * 1e9)
        self.get_logger().info(f"final run: {sum(1 for s in frames if s in refined)} of {len(frames)} frames "
                               f"refined by windows (kept); {len(segments)} run(s) of the others")
        finals, details = [], {}
        for a, b in segments:
            part = {k: {s: r for s, r in v.items() if a - context <= s <= b + context} for k, v in per_frame.items()}
            result, details = self._reconstruct(part, once, carry=self._carry, nice=nice, side=refined.side,
                                                label=f"final run on {a / 1e9:.3f}..{b / 1e9:.3f} s")
            if result.hand.side != refined.side:
                raise InputError(f"the frames {a / 1e9:.3f}..{b / 1e9:.3f} s are a {result.hand.side} hand, the "
                                 f"windows' a {refined.side} one")
            finals.append((result, (a, b)))
        merged = merge_refined(refined, finals, self._carry.grasp_stamp_s)
        details = {**{k: v for k, v in details.items() if k != "timings_s"}, "timings_s": merged.timings_s,
                   "warnings": list(details.get("warnings", [])) + merged.warnings,
                   "final_run": {"mode": "unrefined",
                                 "frames_from_windows": int(sum(1 for s in frames if s in refined)),
                                 "segments_s": [[a / 1e9, b / 1e9] for a, b in segments]}}
        return merged, details

    def _publish_status(self, per_frame: dict[str, dict[int, bytes]], result, live: dict | None = None) -> None:
        """The optimizer's StageStatus after a window or run: frames reconstructed, coverage, latency so far."""
        if self.stage_status is None or not self.stage_status.available:
            return
        live = live or self._live_details(per_frame, [convert.seconds_to_ns(s) for s in result.stamps_s])
        with self._lock:
            stated = len(self.stream.stated())
        self.stage_status.publish(
            "optimizer", convert.seconds_to_ns(result.stamps_s[-1]), frames_processed=result.num_frames,
            processed_stamps_ns=[convert.seconds_to_ns(s) for s in result.stamps_s],
            coverage=live.get("reconstruction_coverage"), stage_coverage=live.get("coverage"),
            hand_states=stated, latency_s=live.get("latency_s"))

    def _publish_states_latency(self, result) -> None:
        """The final run published every state; count the latency of frames that had no state yet."""
        now = time.monotonic()
        with self._lock:
            end = self._eos_at if self._eos_at is not None else now
            for s in result.stamps_s:
                stamp = convert.seconds_to_ns(s)
                if stamp not in self._refined_ns:  # no window reached it: the final run refined it first
                    self._final_only.append(now - end)
                if not self.stream.is_stated(stamp) and stamp in self._arrival:
                    self._latencies.append((stamp, now - self._arrival[stamp]))
                self.stream.mark_stated([stamp])
            self._published_ns = max([self._published_ns, *(convert.seconds_to_ns(s) for s in result.stamps_s)])

    def _reconstruct(self, per_frame: dict[str, dict[int, bytes]], once: dict[str, tuple[int, bytes]],
                     config=None, carry=None, label: str = "run", nice: int | None = None,
                     side: str | None = None, threads: int | None = None):
        """``reisom_core.live.buffers.reconstruct_buffers`` of the buffers (live: on one timeline first), in the run
        worker when there is one (live), else here. Returns (result, details); ``self.obj`` is the sequence's
        object (the markers' mesh)."""
        from reisom_core.live.buffers import HandModelSpec, RunJob, reconstruct_buffers

        job = RunJob(per_frame, once, config or self.config, side=side or self.side or None, carry=carry,
                     carried_side=self._hand_side, timeline=None if self.offline else self.timeline,
                     alignment=self.alignment, label=label, nice=nice, threads=threads,
                     hand_model=HandModelSpec(self.hand_model_kind, self.mano_dir or None, self.config.dtype))
        if self._run_worker is not None:
            outcome = self._run_worker.run(job)
        else:
            last_log = [0.0]

            def progress(stage: str, i: int, total: int) -> None:
                now = time.monotonic()
                if now - last_log[0] > 2.0 or i == total:
                    last_log[0] = now
                    self.get_logger().info(f"{stage}: {i}/{total}")

            outcome = reconstruct_buffers(job, self._hand_model, progress)
        for warning in outcome.log_warnings:
            self.get_logger().warning(warning)
        self.obj = outcome.obj
        job = {k: float(getattr(outcome, k, 0.0)) for k in ("seconds", "prepare_s", "optimize_s", "cpu_s", "queue_s",
                                                             "modules_imported")}
        return outcome.result, {**outcome.details, "job": job}

    def _hand_model(self, side: str):
        with self._model_lock:
            if side not in self._hand_models:
                import torch

                from reisom_core.hand import load_hand_model

                self._hand_models[side] = load_hand_model(side, kind=self.hand_model_kind,
                                                          mano_dir=self.mano_dir or None,
                                                          dtype=getattr(torch, self.config.dtype))
            return self._hand_models[side]

    def _publish_result(self, result) -> dict[str, int]:
        """Publish the result's messages; how many went out on each topic (the run report carries it, so the
        offline run checks its recording against it: reisom_nodes.record_plan)."""
        from reisom_core.io.result_bag import result_messages

        obj = self.obj
        kwargs: dict[str, Any] = {"object_id": obj.object_id,
                                  "translation_threshold_m": self.config.stage_split.eps_o_m,
                                  "rotation_threshold_rad": self.config.stage_split.eps_r_rad}
        if self.publish_markers:
            import numpy as np
            import torch

            model = self._hand_model(result.hand.side)
            dtype = model.v_template.dtype
            with torch.no_grad():
                out = model(torch.as_tensor(np.asarray(result.hand.hand_pose), dtype=dtype),
                            torch.as_tensor(np.asarray(result.hand.betas), dtype=dtype),
                            torch.as_tensor(np.asarray(result.hand.transl), dtype=dtype))
            kwargs.update(hand_vertices_world=out.vertices.double().numpy(),
                          hand_faces=model.faces.cpu().numpy(), object_vertices_obj=obj.vertices_obj,
                          object_faces=obj.faces, object_colors=obj.vertex_colors)
        published: dict[str, int] = {}
        for topic, msg, _ in result_messages(result, **kwargs):
            self.pubs[topic.name].publish_msg(msg)
            published[topic.name] = published.get(topic.name, 0) + 1
        return published

    def _warm_up_worker(self, warm: Any) -> None:
        """The run worker loads the hand models before the first window (which waits for it: one job at a time);
        a failure here is only logged (the first run then loads them, or fails with the reason)."""
        t0 = time.monotonic()
        try:
            self._run_worker.run(warm)
            self.get_logger().info(f"run worker ready in {time.monotonic() - t0:.1f} s")
        except Exception as exc:
            self.get_logger().warning(f"run worker warm-up failed: {exc}")

    def destroy_node(self) -> None:
        if self._run_worker is not None:
            self._run_worker.close()
        super().destroy_node()

    def _report(self, status: str, message: str, num_frames: int, stamp_ns: int, details: dict) -> None:
        msg = new_msg("reisom_msgs/msg/RunReport", header=convert.header(stamp_ns, ""),
                                     node=self.get_name(), status=status, message=message,
                                     num_frames=int(num_frames), details_json=json.dumps(details, default=_jsonable))
        self.pubs[T.RUN_REPORT.name].publish_msg(msg)
        # stay until every subscriber has everything (ending now would drop what is still in flight)
        for pub in self.pubs.values():
            if pub.subscription_count() > 0:
                pub.wait_for_all_acked(30.0)


def nicer_this_thread(steps: int) -> str | None:
    """The calling thread only runs ``steps`` nicer (Linux keeps a nice value per thread; a window's torch runs in
    its own thread, num_threads 1); the error, or None."""
    import os

    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + int(steps)))
    except OSError as exc:
        return str(exc)
    return None


def _jsonable(value: Any) -> Any:
    try:
        import numpy as np

        if isinstance(value, np.ndarray):
            return value.tolist()
        if isinstance(value, np.generic):
            return value.item()
    except ImportError:
        pass
    return str(value)


main = main_for(OptimizerNode)

if __name__ == "__main__":
    main()
