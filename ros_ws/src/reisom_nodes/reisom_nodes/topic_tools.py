"""``topics list|echo|hz``: graph introspection without ros2cli (topic names and types, decoded messages printed
through reisom_core.io, message rates)."""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from typing import Any

from reisom_core.errors import InputError
from reisom_core.io.cdr import deserialize
from reisom_core.io.typestore import has_type

from reisom_nodes.node_base import ReisomNode, qos_for


class _Session:
    """One node in its own context, spinning in a thread, for the duration of a ``with`` block."""

    def __init__(self, name: str, domain_id: int | None) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context, **({} if domain_id is None else {"domain_id": domain_id}))
        self.node = ReisomNode(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass

    def __enter__(self) -> "_Session":
        self.thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(timeout=2.0)
        self.node.destroy_node()
        self.context.try_shutdown()

    def topic_type(self, topic: str, wait_s: float) -> str:
        deadline = time.monotonic() + wait_s
        while True:
            types = dict(self.node.get_topic_names_and_types())
            if topic in types and types[topic]:
                return types[topic][0]
            if time.monotonic() > deadline:
                raise InputError(f"topic {topic} not found on the graph within {wait_s:.0f} s (ROS_DOMAIN_ID, "
                                 "ROS_AUTOMATIC_DISCOVERY_RANGE must match the publisher's)")
            time.sleep(0.1)

    def subscribe(self, topic: str, typename: str, callback) -> None:
        infos = self.node.get_publishers_info_by_topic(topic)
        from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

        kind = "reliable"
        if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos):
            kind = "sensor"
        elif infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos):
            kind = "latched"
        self.node.create_subscription(__import__("reisom_nodes.node_base", fromlist=["rclpy_type"]).rclpy_type(
            typename), topic, callback, qos_for(kind), raw=True)


def list_topics(wait_s: float = 1.5, domain_id: int | None = None, show_types: bool = True) -> list[tuple[str, str]]:
    with _Session("reisom_topics_list", domain_id) as s:
        time.sleep(wait_s)  # discovery
        own = {"/rosout", "/parameter_events"}
        return [(name, ", ".join(types)) for name, types in sorted(s.node.get_topic_names_and_types())
                if name not in own or show_types is None]


def echo(topic: str, count: int = 0, wait_s: float = 10.0, domain_id: int | None = None, out=sys.stdout) -> int:
    """Print each message of ``topic`` (decoded with reisom_core.io); ``count`` 0 = until Ctrl-C."""
    got = [0]
    done = threading.Event()
    with _Session("reisom_topics_echo", domain_id) as s:
        typename = s.topic_type(topic, wait_s)
        if not has_type(typename):
            raise InputError(f"cannot decode {topic}: unknown message type {typename}")

        def on_raw(raw: bytes) -> None:
            print(_format(deserialize(bytes(raw), typename, where=f"topic {topic}")), file=out, flush=True)
            print("---", file=out, flush=True)
            got[0] += 1
            if count and got[0] >= count:
                done.set()

        s.subscribe(topic, typename, on_raw)
        while not done.is_set():
            time.sleep(0.05)
    return got[0]


def hz(topic: str, duration_s: float = 0.0, window: int = 100, wait_s: float = 10.0, domain_id: int | None = None,
       out=sys.stdout) -> float:
    """Print the rate of ``topic`` every second (mean over the last ``window`` messages); returns the last rate.

    For a topic whose messages have a header stamp close to this machine's clock (a live camera's), also the
    delay from the stamp to arrival (median, p95: the latency up to this topic, e.g. frame -> hand state). For
    /reisom/status (typed) and /reisom/report, the live figures each node reported: a stage's processed rate and
    skipped frames, the optimizer's coverage per stage and latency."""
    import numpy as np

    from reisom_core import topics as T

    from reisom_nodes.recorder import header_stamp_ns

    stamps: deque[float] = deque(maxlen=window)
    delays: deque[float] = deque(maxlen=window)
    reports: dict[str, str] = {}
    lock = threading.Lock()
    rate = float("nan")
    with _Session("reisom_topics_hz", domain_id) as s:
        typename = s.topic_type(topic, wait_s)

        def on_raw(raw: bytes) -> None:
            now_ns = time.time_ns()
            stamp = header_stamp_ns(bytes(raw), typename)
            line = _report_line(bytes(raw)) if topic == T.RUN_REPORT.name else \
                _status_line(bytes(raw)) if topic == T.STATUS.name else None
            with lock:
                stamps.append(time.monotonic())
                if stamp is not None and abs(now_ns - stamp) < 3600e9:  # a wall-clock stamp (live camera)
                    delays.append((now_ns - stamp) / 1e9)
                if line is not None:
                    reports[line[0]] = line[1]

        s.subscribe(topic, typename, on_raw)
        t0 = time.monotonic()
        while not duration_s or time.monotonic() - t0 < duration_s:
            time.sleep(1.0)
            with lock:
                if len(stamps) >= 2:
                    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
                    delay = (f"; delay from stamp median {np.median(delays):.3f} s, p95 "
                             f"{np.percentile(delays, 95):.3f} s" if delays else "")
                    print(f"{topic}: average rate {rate:.2f} Hz over {len(stamps)} messages{delay}", file=out,
                          flush=True)
                else:
                    print(f"{topic}: no messages yet", file=out, flush=True)
                for node, line in sorted(reports.items()):
                    print(f"  {node}: {line}", file=out, flush=True)
    return rate


def _status_line(raw: bytes) -> tuple[str, str] | None:
    """(node, one line) of a StageStatus (reisom_nodes.stage_status.status_line)."""
    from reisom_core import topics as T
    from reisom_core.io.cdr import deserialize

    from reisom_nodes.stage_status import status_line

    try:
        return status_line(deserialize(raw, T.STATUS.msgtype))
    except Exception:
        return None


def _report_line(raw: bytes) -> tuple[str, str] | None:
    """(node, one line) of a RunReport: its message, and for a live optimizer run its coverage and latency."""
    import json

    from reisom_core import topics as T
    from reisom_core.io.cdr import deserialize

    try:
        msg = deserialize(raw, T.RUN_REPORT.msgtype)
        details = json.loads(msg.details_json) if msg.details_json else {}
    except Exception:
        return None
    live = details.get("live") if isinstance(details, dict) else None
    line = f"{msg.status}: {msg.message or f'{msg.num_frames} frames'}"
    if live:
        cov = ", ".join(f"{k} {100 * v['duration_fraction']:.0f} %" for k, v in live.get("coverage", {}).items())
        lat = live.get("latency_s") or {}
        line += f"; coverage of the duration: {cov}"
        if lat:
            line += f"; latency frame -> hand state median {lat['median']:.2f} s, p95 {lat['p95']:.2f} s"
    return msg.node, line


def _format(msg: Any, indent: int = 0, max_items: int = 16) -> str:
    """A YAML-like rendering of a rosbags message (long arrays shortened)."""
    import numpy as np

    pad = "  " * indent
    if hasattr(msg, "__dataclass_fields__"):
        lines = []
        for name in msg.__dataclass_fields__:
            if name.startswith("__"):
                continue
            value = getattr(msg, name)
            if hasattr(value, "__dataclass_fields__"):
                lines.append(f"{pad}{name}:\n{_format(value, indent + 1)}")
            else:
                lines.append(f"{pad}{name}: {_format(value, indent + 1)}")
        return "\n".join(lines)
    if isinstance(msg, np.ndarray):
        flat = msg.reshape(-1)
        body = ", ".join(str(v) for v in flat[:max_items].tolist())
        return f"[{body}{', ...' if flat.size > max_items else ''}] ({flat.size} items)"
    if isinstance(msg, list):
        if not msg:
            return "[]"
        shown = "\n".join(f"{pad}- {_format(v, indent + 1).lstrip()}" for v in msg[:max_items])
        return "\n" + shown + (f"\n{pad}- ... ({len(msg)} items)" if len(msg) > max_items else "")
    return repr(msg) if isinstance(msg, str) else str(msg)
