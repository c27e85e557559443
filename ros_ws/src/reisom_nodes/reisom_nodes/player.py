"""The bag player node: publishes an .mcap bag's messages as raw CDR at the recorded timing (``rate`` x) or as fast
as the subscribers acknowledge them (``rate`` 0), then the end-of-sequence marker (what ``ros2 bag play`` does,
plus the marker the optimizer waits for)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io import BagReader
from reisom_core.io.convert.stamps import header

from reisom_nodes.node_base import RawPublisher, ReisomNode, main_for, parse_counts, qos_kind_of, wait_for_matched


@dataclass
class PlayStats:
    """What a run of the player published."""

    messages: int = 0
    bytes: int = 0
    seconds: float = 0.0
    last_stamp_ns: int = 0
    stalled_s: float = 0.0  # rate > 0: time the playback was delayed by publishing stalls

    @property
    def msgs_per_s(self) -> float:
        return self.messages / self.seconds if self.seconds > 0 else float("nan")

    @property
    def mb_per_s(self) -> float:
        return self.bytes / 1e6 / self.seconds if self.seconds > 0 else float("nan")


class PlayerNode(ReisomNode):
    """Plays one bag; ``done`` is set when everything (and the end-of-sequence marker) was published."""

    def __init__(self, *, context=None, parameters=None, progress: Callable[[int, int], None] | None = None,
                 node_name: str = "reisom_player") -> None:
        super().__init__(node_name, context=context, parameters=parameters)
        self.bag_path = self.declare("bag", "", "the .mcap bag (or rosbag2 folder holding one) to play")
        self.rate = float(self.declare("rate", 1.0, "playback speed: 1.0 = recorded timing, 2.0 = twice as fast, "
                                                    "0 = as fast as every subscriber acknowledges each message"))
        self.only = self.declare("topics", [], "topics to play (empty: all topics of the bag)")
        self.exclude = self.declare("exclude_topics", [], "topics of the bag not to play")
        self.wait_for = parse_counts(self.declare(
            "wait_for_subscribers", [], "TOPIC=COUNT: wait until each topic has COUNT subscribers before playing"),
            "wait_for_subscribers")
        self.wait_timeout_s = float(self.declare("wait_timeout_s", 30.0,
                                                 "how long to wait for wait_for_subscribers before failing"))
        self.start_delay_s = float(self.declare("start_delay_s", 0.0, "pause before the first message, s"))
        self.ack_timeout_s = float(self.declare("ack_timeout_s", 60.0,
                                                "how long the subscribers may take to acknowledge the last messages"))
        self.pace_topics = self.declare("pace_topics", [],
                                        "rate 0: topics whose header stamps tell how far the graph's stages got "
                                        "(e.g. /reisom/hand/estimates); frames are not played more than "
                                        "pace_window ahead of every one of them")
        self.pace_window = int(self.declare("pace_window", 8, "frames the player may run ahead of pace_topics"))
        self.pace_timeout_s = float(self.declare("pace_timeout_s", 300.0,
                                                 "fail when a pace topic makes no progress for this long"))
        self.prime_s = float(self.declare("prime_s", 0.0,
                                          "before playing, publish the first frame (the messages at the first "
                                          "stamp) again and again for this long at the bag's rate: new DDS "
                                          "connections deliver their first messages late (about 1 s measured on "
                                          "a loaded machine), which would eat the start of a short stream; "
                                          "nodes that drop repeated stamps process it once (bench live)"))
        self.max_lag_s = float(self.declare("max_lag_s", 0.1,
                                            "rate > 0: when a message is this late (s), the rest of the bag is "
                                            "delayed instead of sent in a burst (a camera does not catch up)"))
        self.end_of_sequence = bool(self.declare("end_of_sequence", True,
                                                 f"publish {T.END_OF_SEQUENCE.name} after the last message"))
        self.announce_sequence = bool(self.declare(
            "announce_sequence", False, f"check the bag's frame stamps (reisom_core.io.frame_plan) and publish "
            f"the frame count and stamps on {T.SEQUENCE.name} before the first frame (set by reisom reconstruct)"))
        if not self.bag_path:
            raise InputError("player: parameter 'bag' is empty (give the .mcap to play)")
        if self.rate < 0:
            raise InputError(f"player: rate must be >= 0, got {self.rate}")
        self.reader = BagReader(self.bag_path)
        names = [t for t in self.reader.topics if not self.only or t in self.only]
        names = [t for t in names if t not in self.exclude and self.reader.topics[t].count > 0]
        missing = [t for t in self.only if t not in self.reader.topics]
        if missing:
            raise InputError(f"player: bag {self.reader.path} has no topic(s) {', '.join(missing)}")
        self.topic_names = names
        self.publishers_by_topic: dict[str, RawPublisher] = {
            t: self.raw_publisher(t, self.reader.topics[t].msgtype) for t in names}
        self.eos_pub = self.raw_publisher(T.END_OF_SEQUENCE) if self.end_of_sequence else None
        self.frame_plan = None
        self.sequence_pub = None
        if self.announce_sequence:
            from reisom_core.io.frame_plan import frame_plan

            self.frame_plan = frame_plan(self.bag_path)  # refuses inconsistent stamps before anything is played
            self.sequence_pub = self.raw_publisher(T.SEQUENCE)
        self.total = sum(self.reader.topics[t].count for t in names)
        self.stats = PlayStats()
        self._progress = progress
        self._stop = threading.Event()
        self._paced: dict[str, int] = {t: -1 for t in self.pace_topics}
        self._pace_lock = threading.Lock()
        for topic in self.pace_topics:
            self.raw_subscription(topic, lambda raw, t=topic: self._on_pace(t, raw), kind="reliable")
        self._thread = threading.Thread(target=self.guarded(self._play, "playback"), name="reisom_player",
                                        daemon=True)
        self._thread.start()

    def _on_pace(self, topic: str, raw: bytes) -> None:
        from reisom_nodes.recorder import header_stamp_ns

        from reisom_core.topics import by_name

        stamp = header_stamp_ns(bytes(raw), by_name(topic).msgtype)
        if stamp is not None:
            with self._pace_lock:
                self._paced[topic] = max(self._paced[topic], stamp)

    def _wait_for_pace(self, frame_stamps: list[int]) -> None:
        """Block until every pace topic reached the frame ``pace_window`` frames back."""
        if not self._paced or len(frame_stamps) <= self.pace_window:
            return
        target = frame_stamps[-1 - self.pace_window]
        last_progress = time.monotonic()
        seen = dict(self._paced)
        while not self._stop.is_set() and self.context.ok():
            with self._pace_lock:
                lagging = {t: s for t, s in self._paced.items() if s < target}
                now = dict(self._paced)
            if not lagging:
                return
            if now != seen:
                seen, last_progress = now, time.monotonic()
            elif time.monotonic() - last_progress > self.pace_timeout_s:
                raise InputError(f"player: no progress on {', '.join(lagging)} for {self.pace_timeout_s:.0f} s "
                                 f"(waiting for the frame stamped {target} ns)")
            time.sleep(0.005)

    def _wait_for_subscribers(self) -> None:
        pubs = dict(self.publishers_by_topic)
        if self.eos_pub is not None:
            pubs[T.END_OF_SEQUENCE.name] = self.eos_pub
        lacking = wait_for_matched(pubs, self.wait_for, self.wait_timeout_s, self._stop.is_set)
        if lacking:
            detail = ", ".join(f"{t} {why}" for t, why in lacking.items())
            raise InputError(f"player: subscribers did not appear within {self.wait_timeout_s:.0f} s ({detail})")

    def _announce(self) -> None:
        import json

        from reisom_core.io import new_msg

        plan = self.frame_plan
        self.sequence_pub.publish_msg(new_msg(
            "reisom_msgs/msg/RunReport", header=header(plan.stamps_ns[-1], T.FRAME_CAMERA), node=self.get_name(),
            status="sequence", message=f"{plan.frames} frames from {self.reader.path}", num_frames=plan.frames,
            details_json=json.dumps({"stamps_ns": plan.stamps_ns, "reference": plan.reference,
                                     "topics": plan.topics})))

    def _prime(self) -> None:
        first: list = []
        for raw in self.reader.raw_messages(self.topic_names):
            if first and raw.stamp_ns != first[0].stamp_ns:
                break
            if not first:
                first.append(raw)
            elif qos_kind_of(raw.topic) != "latched":  # latched ones (the prompt) go out once, when played
                first.append(raw)
        first = [raw for raw in first if qos_kind_of(raw.topic) != "latched"]
        period = 1 / 30.0
        stamps = sorted({raw.stamp_ns for raw in self.reader.raw_messages(T.CAMERA_INFO.name)}) \
            if T.CAMERA_INFO.name in self.topic_names else []
        if len(stamps) > 1:
            period = (stamps[1] - stamps[0]) / 1e9
        end = time.monotonic() + self.prime_s
        while time.monotonic() < end and not self._stop.is_set() and self.context.ok():
            for raw in first:
                self.publishers_by_topic[raw.topic].publish_raw(raw.data)
            time.sleep(period / max(self.rate, 1e-6))

    def _play(self) -> None:
        self._wait_for_subscribers()
        if self.sequence_pub is not None:
            self._announce()
        if self.prime_s > 0:
            self._prime()
        if self.start_delay_s > 0:
            time.sleep(self.start_delay_s)
        t_wall0 = time.monotonic()
        t_bag0: int | None = None
        frame_stamps: list[int] = []
        for raw in self.reader.raw_messages(self.topic_names):
            if self._stop.is_set() or not self.context.ok():
                return
            if t_bag0 is None:  # the clock starts at the first message (not before reading its chunk): at rate
                t_bag0 = raw.stamp_ns  # 1.0 the stream keeps the camera's timing from its first frame on
                t_wall0 = time.monotonic()
            if self.rate > 0:
                due = t_wall0 + (raw.stamp_ns - t_bag0) / 1e9 / self.rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                elif -delay > self.max_lag_s:  # stalled (a slow first publish, a busy machine): keep the
                    t_wall0 -= delay  # stream's spacing from here on, as a camera would, instead of a burst
                    self.stats.stalled_s -= delay
            if self.rate == 0 and self._paced and raw.topic == T.CAMERA_INFO.name:
                frame_stamps.append(raw.stamp_ns)  # a new frame: stay within pace_window of the slowest stage
                self._wait_for_pace(frame_stamps)
            pub = self.publishers_by_topic[raw.topic]
            pub.publish_raw(raw.data)
            self.stats.messages += 1
            self.stats.bytes += len(raw.data)
            self.stats.last_stamp_ns = max(self.stats.last_stamp_ns, raw.stamp_ns)
            if self._progress is not None:
                self._progress(self.stats.messages, self.total)
        self.stats.seconds = time.monotonic() - t_wall0
        # The end marker goes out at once: its readers wait for every topic to reach its stamp, so no ordering
        # across topics is needed. Then stay until every subscriber acknowledged everything (leaving earlier
        # would drop what is still in flight).
        pubs = list(self.publishers_by_topic.values())
        if self.eos_pub is not None:
            self.eos_pub.publish_msg(header(self.stats.last_stamp_ns, T.FRAME_CAMERA))
            pubs.append(self.eos_pub)
        for pub in pubs:
            if pub.subscription_count() > 0:
                pub.wait_for_all_acked(self.ack_timeout_s)
        stalls = f" (delayed {self.stats.stalled_s:.2f} s by publishing stalls)" if self.stats.stalled_s else ""
        self.get_logger().info(f"played {self.stats.messages} messages ({self.stats.bytes / 1e6:.1f} MB) in "
                               f"{self.stats.seconds:.2f} s{stalls}")
        self.done.set()

    def stop(self) -> None:
        self._stop.set()

    def destroy_node(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        self.reader.close()
        super().destroy_node()


main = main_for(PlayerNode)

if __name__ == "__main__":
    main()
