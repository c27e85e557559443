"""What the perception nodes share: stamp synchronizers that assemble per-frame inputs (RGB, depth, calibration,
mask, camera pose) into ``reisom_core.perception.Frame`` objects, and a base class that builds the stage's backend
from its parameters (PerceptionConfig YAML + overrides + the CLI backend choice).

Two ways to take frames, chosen by the node's ``offline`` parameter:

* offline (``StampSync``): every frame, in stamp order (``reisom reconstruct``/``perceive``; the player waits for
  the slowest stage).
* live (``LatestFrameSync``): a camera does not wait. Messages are only stored as they arrive; a worker thread
  takes the newest complete frame, processes it, and skips every older one (no backlog, so a slow stage lags by
  at most one frame's processing time instead of falling further behind). The node reports its processed rate
  and the stamps it skipped every ``status_period_s``. ``max_rate_hz`` caps a stage's rate (it waits before taking
  the next frame), so the stages that need fewer frames (mask, scene, object pose: interpolated in between) leave
  the shared cores to the hand stage: typed on /reisom/status (reisom_msgs/StageStatus,
  ``reisom_nodes.stage_status``) and in a RunReport's details_json on /reisom/report.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io import convert
from reisom_core.io.cdr import deserialize

from reisom_nodes.node_base import ReisomNode
from reisom_nodes.recorder import header_stamp_ns

# How many later complete frames may wait for an incomplete earlier one before it is given up (live streams).
MAX_PENDING = 64


class StampSync:
    """Collects messages of ``topics`` by header stamp and calls ``on_frame(stamp_ns, {topic: decoded})`` once
    every topic has a message at that stamp, in increasing stamp order."""

    def __init__(self, node: ReisomNode, topics: list[T.Topic], on_frame: Callable[[int, dict[str, Any]], None],
                 max_pending: int = MAX_PENDING) -> None:
        self.node = node
        self.topics = topics
        self.on_frame = on_frame
        self.max_pending = max_pending
        self._parts: dict[int, dict[str, bytes]] = {}
        self._last_emitted = -1
        self._lock = threading.Lock()
        for topic in topics:
            node.raw_subscription(topic, lambda raw, t=topic: self._on_raw(t, bytes(raw)))

    def _on_raw(self, topic: T.Topic, raw: bytes) -> None:
        stamp = header_stamp_ns(raw, topic.msgtype)
        if stamp is None or stamp <= self._last_emitted:
            return
        with self._lock:
            self._parts.setdefault(stamp, {})[topic.name] = raw
            ready = self._take_ready()
        for stamp_ns, parts in ready:
            decoded = {name: deserialize(data, T.by_name(name).msgtype, where=f"topic {name}")
                       for name, data in parts.items()}
            self.on_frame(stamp_ns, decoded)

    def _take_ready(self) -> list[tuple[int, dict[str, bytes]]]:
        names = {t.name for t in self.topics}
        out = []
        for stamp in sorted(self._parts):
            parts = self._parts[stamp]
            if set(parts) >= names:
                out.append((stamp, self._parts.pop(stamp)))
                self._last_emitted = stamp
                continue
            complete_after = sum(1 for s, p in self._parts.items() if s > stamp and set(p) >= names)
            if complete_after > self.max_pending:
                missing = sorted(names - set(parts))
                self.node.get_logger().warning(f"frame at {stamp} ns never got {', '.join(missing)}: skipped")
                del self._parts[stamp]
                continue
            break
        return out


@dataclass
class FrameStats:
    """What a live stage did with the frames it saw: processed and skipped stamps, and processing times."""

    processed: int = 0
    skipped: int = 0
    last_processed_ns: int = -1
    first_processed_ns: int = -1
    recent_done: deque = field(default_factory=lambda: deque(maxlen=300))  # monotonic end time of each frame
    busy_s: float = 0.0
    new_skipped: list[int] = field(default_factory=list)  # stamps skipped since the last report
    new_processed: list[int] = field(default_factory=list)  # stamps processed since the last report

    def rate_hz(self, window_s: float = 5.0) -> float:
        """Frames processed per second over the last ``window_s`` (0 when none)."""
        now = time.monotonic()
        done = [t for t in self.recent_done if now - t <= window_s]
        if len(done) < 2:
            return 0.0
        return (len(done) - 1) / max(1e-6, done[-1] - done[0])


class LatestFrameSync:
    """Live synchronizer: stores messages of ``topics`` by header stamp as they arrive, and a worker thread calls
    ``on_frame(stamp_ns, {topic: decoded})`` on the newest stamp that has every topic, skipping every older one.

    At most ``max_pending`` stamps are kept (the oldest incomplete ones go first, counted as skipped): enough for
    a topic that comes later than the images (a mask after its stage worked on the frame).

    ``prefetch(stamp_ns, decoded)``: a stage in two halves, the first of which can run elsewhere a frame ahead
    (the hand stage's detection in its worker process while this process fits the frame before). With it, a frame
    is announced to ``prefetch`` before ``on_frame`` gets it, and while ``on_frame`` works on a frame, the first
    complete frame to arrive (the newest; older ones skipped) is taken at once by a second thread and announced,
    so that its first half runs meanwhile; it is the next frame ``on_frame`` gets. Frames still go to ``prefetch``
    and ``on_frame`` in stamp order, each once, and none waits in a backlog (at most one frame is announced
    ahead, and it is at most one ``on_frame`` old when its turn comes). Not with ``max_rate_hz`` (a capped stage
    takes its frames only when its period is over). The frame announced ahead when the sync stops is dropped
    (neither processed nor skipped)."""

    def __init__(self, node: ReisomNode, topics: list[T.Topic], on_frame: Callable[[int, dict[str, Any]], None],
                 max_pending: int = MAX_PENDING, history: tuple[str, ...] = (), max_rate_hz: float = 0.0,
                 prefetch: Callable[[int, dict[str, Any]], Any] | None = None) -> None:
        self.node = node
        self.min_period_s = 1.0 / max_rate_hz if max_rate_hz > 0 else 0.0
        self.topics = topics
        self.names = {t.name for t in topics}
        self.on_frame = on_frame
        self.prefetch = prefetch
        self.max_pending = max_pending
        self.stats = FrameStats()
        self._history: dict[str, dict[int, bytes]] = {name: {} for name in history}  # last max_pending per topic
        self._parts: dict[int, dict[str, bytes]] = {}
        self._cond = threading.Condition()
        self._stop = threading.Event()
        for topic in topics:
            node.raw_subscription(topic, lambda raw, t=topic: self._on_raw(t, bytes(raw)))
        self._ahead: tuple[int, dict[str, Any], float] | None = None  # announced to prefetch, not yet processed
        self._working = False  # on_frame is working on a frame
        self._announcing = False  # a frame is being announced to prefetch
        self._thread = threading.Thread(target=self._work, name=f"{node.get_name()}_frames", daemon=True)
        self._thread.start()
        self._announcer = None
        if prefetch is not None and self.min_period_s <= 0:
            self._announcer = threading.Thread(target=self._announce, name=f"{node.get_name()}_ahead", daemon=True)
            self._announcer.start()

    def _on_raw(self, topic: T.Topic, raw: bytes) -> None:
        stamp = header_stamp_ns(raw, topic.msgtype)
        with self._cond:
            if stamp is None or stamp <= self.stats.last_processed_ns:
                return  # older than what the stage already processed: it was skipped
            self._parts.setdefault(stamp, {})[topic.name] = raw
            kept = self._history.get(topic.name)
            if kept is not None:
                kept[stamp] = raw
                while len(kept) > self.max_pending:
                    del kept[min(kept)]
            while len(self._parts) > self.max_pending:
                self._skip(min(self._parts))
            if set(self._parts[stamp]) >= self.names:
                self._cond.notify()

    def _skip(self, stamp: int) -> None:
        del self._parts[stamp]
        self.stats.skipped += 1
        self.stats.new_skipped.append(stamp)

    def _newest_complete(self) -> int | None:
        complete = [s for s, p in self._parts.items() if set(p) >= self.names]
        return max(complete) if complete else None

    def _take_newest(self) -> tuple[int, dict[str, bytes]] | None:
        """The newest complete frame's stamp and messages, every older stamp skipped (None: none complete).
        Called with ``_cond`` held."""
        stamp = self._newest_complete()
        if stamp is None:
            return None
        parts = self._parts.pop(stamp)
        for older in [s for s in self._parts if s < stamp]:
            self._skip(older)
        self.stats.last_processed_ns = stamp
        return stamp, parts

    @staticmethod
    def _decoded(parts: dict[str, bytes]) -> dict[str, Any]:
        return {name: deserialize(data, T.by_name(name).msgtype, where=f"topic {name}") for name, data in parts.items()}

    def _work(self) -> None:
        started = -float("inf")
        last_end = -float("inf")  # when the previous frame was done (a frame announced ahead is busy from then on)
        while not self._stop.is_set():
            with self._cond:
                while self._announcing and not self._stop.is_set():  # a frame is being announced: it is next
                    self._cond.wait(timeout=0.2)
                ahead, self._ahead = self._ahead, None
            if ahead is not None:
                stamp, decoded, t_taken = ahead
            else:
                wait = started + self.min_period_s - time.monotonic()
                if wait > 0:  # rate cap: the frames arriving meanwhile wait (only the newest is taken)
                    self._stop.wait(wait)
                    continue
                with self._cond:
                    taken = self._take_newest()
                    if taken is None:
                        self._cond.wait(timeout=0.2)
                        continue
                stamp, parts = taken
                t_taken = time.monotonic()
                decoded = self._decoded(parts)
                if self.prefetch is not None:
                    self.prefetch(stamp, decoded)  # guarded by the node, as on_frame
            started = t_taken
            t0 = max(t_taken, last_end)
            with self._cond:
                self._working = True  # the announcer may take the next frame meanwhile
                self._cond.notify_all()
            try:
                used = self.on_frame(stamp, decoded)  # guarded by the node: a failure ends the node, not this thread
            finally:
                with self._cond:
                    self._working = False
            last_end = time.monotonic()
            with self._cond:
                if used is False:  # the node could not use the frame yet (e.g. no object model): skipped
                    self.stats.skipped += 1
                    self.stats.new_skipped.append(stamp)
                    continue
                self.stats.processed += 1
                if self.stats.first_processed_ns < 0:
                    self.stats.first_processed_ns = stamp
                    self.node.get_logger().info(f"first frame processed: {stamp} ns ({time.monotonic() - t0:.2f} s; "
                                                f"{self.stats.skipped} skipped before it)")
                self.stats.busy_s += time.monotonic() - t0
                self.stats.recent_done.append(time.monotonic())
                self.stats.new_processed.append(stamp)
            if self.node.fatal_error is not None:
                return

    def _announce(self) -> None:
        """With ``prefetch``: while ``on_frame`` works on a frame and none is announced ahead yet, the newest
        complete frame (older ones skipped) is announced as soon as it is there; it is the worker's next frame."""
        while not self._stop.is_set():
            with self._cond:
                if not (self._working and self._ahead is None and self._newest_complete() is not None):
                    self._cond.wait(timeout=0.2)
                    continue
                stamp, parts = self._take_newest()
                self._announcing = True
            try:
                decoded = self._decoded(parts)
                if self.node.fatal_error is None:
                    self.prefetch(stamp, decoded)  # guarded by the node
                    with self._cond:
                        self._ahead = (stamp, decoded, time.monotonic())
            finally:
                with self._cond:
                    self._announcing = False
                    self._cond.notify_all()
            if self.node.fatal_error is not None:
                return

    def processed_late(self, stamps_ns: list[int]) -> None:
        """Frames that ``on_frame`` could not use when it got them (counted as skipped: the object pose's frames
        before the object model) and that the node processed later: counted as processed instead (a skip already
        reported stays in that report)."""
        with self._cond:
            for stamp in stamps_ns:
                self.stats.skipped = max(0, self.stats.skipped - 1)
                if stamp in self.stats.new_skipped:
                    self.stats.new_skipped.remove(stamp)
                self.stats.processed += 1
                self.stats.new_processed.append(stamp)
                if self.stats.first_processed_ns < 0 or stamp < self.stats.first_processed_ns:
                    self.stats.first_processed_ns = stamp
            if stamps_ns:
                self.stats.recent_done.append(time.monotonic())

    def recent(self, topic: str, stamp_ns: int) -> Any | None:
        """The decoded message of ``topic`` (one named in ``history``) at ``stamp_ns``, if still kept."""
        with self._cond:
            raw = self._history.get(topic, {}).get(stamp_ns)
        return None if raw is None else deserialize(raw, T.by_name(topic).msgtype, where=f"topic {topic}")

    def take_report(self) -> dict[str, Any]:
        """The stage's progress (JSON-ready) with the stamps processed and skipped since the last call."""
        with self._cond:
            st = self.stats
            out = {"frames_processed": st.processed, "frames_skipped": st.skipped,
                   "processed_hz": round(st.rate_hz(), 3), "busy_s": round(st.busy_s, 3),
                   "first_processed_ns": st.first_processed_ns, "last_processed_ns": st.last_processed_ns,
                   "processed_stamps_ns": list(st.new_processed), "skipped_stamps_ns": list(st.new_skipped)}
            st.new_processed.clear()
            st.new_skipped.clear()
        return out

    def stop(self) -> None:
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        for thread in (self._thread, self._announcer):
            if thread is not None and thread.is_alive() and threading.current_thread() is not thread:
                thread.join(timeout=5.0)


class PerceptionNode(ReisomNode):
    """Base of the five perception nodes: ``stage`` is the PerceptionConfig section the node runs."""

    stage = ""

    def __init__(self, node_name: str, *, context=None, parameters=None) -> None:
        super().__init__(node_name, context=context, parameters=parameters)
        self.config_file = self.declare("config_file", "", "PerceptionConfig YAML (empty: defaults)")
        self.overrides = self.declare("overrides", [], "PerceptionConfig overrides, key.sub=value")
        self.backend_choice = self.declare("backend", "", "backend choice as the CLI takes it: cpu, foundation or "
                                                          "stage=name,...")
        from reisom_nodes.perception_params import perception_config_of

        self.config = perception_config_of(self.config_file, self.backend_choice, list(self.overrides))
        self.status_period_s = float(self.declare("status_period_s", 1.0,
                                                  "live: how often to report the processed rate and skipped frames "
                                                  f"on {T.RUN_REPORT.name} (0: never)"))
        self.max_rate_hz = float(self.declare("max_rate_hz", 0.0,
                                              "live: process at most this many frames per second (0: as many as "
                                              "the stage can); the others are skipped"))
        self.threads = int(self.declare("threads", 1, "live: OpenCV/torch threads of this stage (several stages "
                                                     "share the cores; 0: the libraries' default)"))
        depth_source = self.declare("depth_source", "sensor",
                                    f"sensor: {T.DEPTH.name}; estimated: the scene stage's {T.ESTIMATED_DEPTH.name} "
                                    "(RGB-only input); none: no depth at all (the CPU RGB-only default)")
        if depth_source not in ("sensor", "estimated", "none"):
            raise InputError(f"{node_name}: depth_source must be sensor, estimated or none, got {depth_source!r}")
        self.depth_input = {"sensor": T.DEPTH, "estimated": T.ESTIMATED_DEPTH, "none": None}[depth_source]
        if depth_source == "none":  # the stages left on "cpu" take their RGB-only CPU backends
            from reisom_core.perception.backends import rgb_only_config

            self.config = rgb_only_config(self.config)
        from reisom_nodes.node_base import parse_counts

        self.wait_for = parse_counts(self.declare(
            "wait_for_subscribers", [], "offline: TOPIC=COUNT, before the first frame wait until this node's "
            "publisher of TOPIC matched COUNT subscriptions (what it publishes earlier never reaches a late one)"),
            "wait_for_subscribers")
        self.wait_timeout_s = float(self.declare("wait_timeout_s", 30.0, "how long to wait for wait_for_subscribers "
                                                 "before going on with a warning"))
        self._outputs_matched = not self.wait_for
        self.frames_seen = 0
        self.sync: StampSync | LatestFrameSync | None = None
        self._status_pub = None
        self.subscribe_end_of_sequence()

    def frame_sync(self, topics: list[T.Topic | None], on_frame: Callable[[int, dict[str, Any]], Any],
                   where: str, history: tuple[str, ...] = (),
                   prefetch: Callable[[int, dict[str, Any]], Any] | None = None) -> StampSync | LatestFrameSync:
        """The synchronizer of this node's per-frame inputs: every frame offline, the newest frame live (``history``:
        topics whose recent messages stay available through ``sync.recent``). ``on_frame`` returning False
        means the frame could not be used yet (counted as skipped). ``None`` topics (no depth) are left out.
        ``prefetch``: live only, each frame announced before ``on_frame`` gets it, the next one while ``on_frame``
        works on the one before (``LatestFrameSync``)."""
        topics = [t for t in topics if t is not None]
        guarded = self.guarded(on_frame, where)
        if self.offline:
            def first_matched(stamp_ns: int, parts: dict[str, Any]) -> Any:
                if not self._outputs_matched:
                    self._await_outputs_matched()
                return guarded(stamp_ns, parts)

            return StampSync(self, topics, first_matched)
        sync = LatestFrameSync(self, topics, guarded, history=history, max_rate_hz=self.max_rate_hz,
                               prefetch=None if prefetch is None else self.guarded(prefetch, f"{where} (prefetch)"))
        if self.status_period_s > 0:
            from reisom_nodes.stage_status import StatusPublisher

            self._status_pub = self.raw_publisher(T.RUN_REPORT)
            self._stage_status = StatusPublisher(self)
            self._status_at = (time.monotonic(), 0.0)  # (when, busy_s) at the previous status
            self.create_timer(self.status_period_s, self.guarded(self._report_status, "status report"))
        return sync

    def _await_outputs_matched(self) -> None:
        """Once, before the first frame's outputs: wait for ``wait_for_subscribers`` (bounded; a shortfall is
        warned about, and the optimizer's completeness check names any frame it then lacks)."""
        from reisom_nodes.node_base import wait_for_matched

        self._outputs_matched = True
        lacking = wait_for_matched(self.raw_publishers, self.wait_for, self.wait_timeout_s,
                                   lambda: not self.context.ok())
        if lacking:
            detail = ", ".join(f"{t} {why}" for t, why in lacking.items())
            self.get_logger().warning(f"subscribers did not appear within {self.wait_timeout_s:.0f} s: {detail}; "
                                      "going on (early outputs may not reach them)")

    def _report_status(self) -> None:
        from reisom_core.io import new_msg

        assert isinstance(self.sync, LatestFrameSync) and self._status_pub is not None
        report = {"stage": self.stage, **self.sync.take_report()}
        if not report["processed_stamps_ns"] and not report["skipped_stamps_ns"]:
            return  # nothing new (no camera, or the stream ended)
        message = (f"{self.stage}: processed {report['frames_processed']} frames "
                   f"({report['processed_hz']:.1f} frames/s), skipped {report['frames_skipped']}")
        stamp = max(report["last_processed_ns"], 0)
        now, (then, busy_then) = time.monotonic(), self._status_at
        self._status_at = (now, report["busy_s"])
        self._stage_status.publish(
            self.stage, stamp, frames_processed=report["frames_processed"], frames_skipped=report["frames_skipped"],
            processed_hz=report["processed_hz"], busy_fraction=min(1.0, (report["busy_s"] - busy_then) /
                                                                   max(now - then, 1e-6)),
            processed_stamps_ns=report["processed_stamps_ns"], skipped_stamps_ns=report["skipped_stamps_ns"])
        self._status_pub.publish_msg(new_msg(
            "reisom_msgs/msg/RunReport", header=convert.header(stamp, ""), node=self.get_name(), status="ok",
            message=message, num_frames=int(report["frames_processed"]), details_json=json.dumps(report)))

    def destroy_node(self) -> None:
        if isinstance(self.sync, LatestFrameSync):
            self.sync.stop()
        super().destroy_node()

    def build_backend(self, stage: str, before_warm_up: Callable[[Any], Any] | None = None) -> Any:
        """The stage's backend; live, with its library threads limited (``threads``) and warmed up (models
        loaded before the first frame, where the backend can: ``warm_up()``; ``before_warm_up(backend)`` runs
        just before it)."""
        import sys

        from reisom_core.perception import build_backends

        backends = build_backends(self.config, stages=(stage,))
        backend = getattr(backends, stage)
        self.get_logger().info(f"{stage} backend: {backend.name}")
        if not self.offline and self.threads > 0:
            import cv2

            cv2.setNumThreads(self.threads)
            if "torch" in sys.modules:
                sys.modules["torch"].set_num_threads(self.threads)
        if not self.offline and before_warm_up is not None:
            before_warm_up(backend)
        warm_up = getattr(backend, "warm_up", None)
        if not self.offline and callable(warm_up):
            t0 = time.monotonic()
            warm_up()
            self.get_logger().info(f"{stage} backend warmed up in {time.monotonic() - t0:.1f} s")
        return backend

    def frame_of(self, stamp_ns: int, parts: dict[str, Any]):
        """The perception Frame of one synchronized set of camera messages."""
        from reisom_core.perception import Frame

        rgb = convert.msg_to_rgb(parts[T.RGB.name], T.RGB.name)
        intrinsics = convert.msg_to_intrinsics(parts[T.CAMERA_INFO.name], T.CAMERA_INFO.name)
        name = self.depth_input.name if self.depth_input is not None else None
        depth = convert.msg_to_depth(parts[name], name) if name in parts else None
        frame = Frame(index=self.frames_seen, stamp_s=stamp_ns / 1e9, rgb=rgb, depth_m=depth, intrinsics=intrinsics)
        self.frames_seen += 1
        return frame

    def mask_of(self, index: int, parts: dict[str, Any]):
        from reisom_core.perception import MaskEstimate

        mask = convert.msg_to_mask(parts[T.OBJECT_MASK.name], T.OBJECT_MASK.name)
        return MaskEstimate(index=index, mask=mask, lost=not bool(mask.any()), score=1.0 if mask.any() else 0.0)

    def camera_of(self, frame, parts: dict[str, Any]):
        """CameraEstimate of a frame from its scene -> camera transform and the frame's depth."""
        import numpy as np

        from reisom_core.perception import CameraEstimate

        T_scene_cam = None
        for tf in convert.tf_message_to_transforms(parts[T.TF.name], T.TF.name):
            if tf.parent == T.FRAME_SCENE and tf.child == T.FRAME_CAMERA:
                T_scene_cam = tf.T_parent_child
        if T_scene_cam is None:
            raise InputError(f"{T.TF.name} at {frame.stamp_s:.6f} s has no {T.FRAME_SCENE} -> {T.FRAME_CAMERA}")
        depth = frame.depth_m if frame.depth_m is not None else np.zeros(frame.rgb.shape[:2], np.float32)
        return CameraEstimate(index=frame.index, T_scene_cam=T_scene_cam, depth_m=depth, intrinsics=frame.intrinsics)

    # --- end of sequence ----------------------------------------------------------------------------------------
    def subscribe_end_of_sequence(self) -> None:
        self.msg_subscription(T.END_OF_SEQUENCE, lambda msg: self.on_end_of_sequence(convert.stamp_to_ns(msg.stamp)))

    def on_end_of_sequence(self, stamp_ns: int) -> None:
        """Called when the player's end-of-sequence marker arrives (nodes with whole-sequence outputs publish)."""
