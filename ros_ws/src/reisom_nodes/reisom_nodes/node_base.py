"""What every reisom rclpy node shares: the loopback default, QoS per reisom topic, raw-CDR publish/subscribe
through reisom_core.io.cdr, described parameters (loadable from a ROS params YAML), and a ``main()`` runner that
shuts down cleanly on Ctrl-C and exits non-zero when the node failed.

rclpy is used as transport only: nodes publish and receive the CDR bytes that reisom_core.io makes and reads, so
the message conversions live once, in reisom_core.io.convert.
"""

from __future__ import annotations

import importlib
import os
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

LOOPBACK_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"
nodes_created = 0  # reisom nodes made in this process (run_scope: the DDS profile is fixed once one exists)


def ensure_loopback() -> None:
    """Keep DDS discovery on this machine unless the user chose a range (call before ``rclpy.init``)."""
    if not os.environ.get(LOOPBACK_ENV):
        os.environ[LOOPBACK_ENV] = "LOCALHOST"


def ensure_transport_defaults() -> None:
    """Use reisom's Fast DDS profile (fast heartbeats, see fastdds_profile.xml) unless the user gave one."""
    if not (os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE") or os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE")):
        profile = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fastdds_profile.xml")
        if os.path.isfile(profile):
            os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = profile


ensure_loopback()
ensure_transport_defaults()

import rclpy  # noqa: E402  (after the loopback default, on purpose)
from rclpy.context import Context  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import (  # noqa: E402
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rcl_interfaces.msg import ParameterDescriptor  # noqa: E402

from reisom_core import topics as T  # noqa: E402
from reisom_core.errors import InputError, ReisomError  # noqa: E402
from reisom_core.io import cdr  # noqa: E402

# Queue depths. Live: the newest frames matter (sensor data drops old ones). Offline (``offline`` parameter, set
# by ``reisom reconstruct``/``perceive``): every message matters, so every topic is reliable with a deep queue.
LIVE_SENSOR_DEPTH = 5
LIVE_RELIABLE_DEPTH = 10
LATCHED_DEPTH = 10
OFFLINE_DEPTH = 10000


def qos_for(kind: T.QosKind | T.Topic, *, offline: bool = False, depth: int | None = None) -> QoSProfile:
    """The QoS profile of a reisom topic kind: ``sensor`` (best effort, shallow), ``reliable``, ``latched``
    (reliable + transient local, so late subscribers get the last messages). ``offline`` makes every kind reliable
    with a deep queue (no message dropped while a slow stage works)."""
    if isinstance(kind, T.Topic):
        kind = kind.qos
    if kind == "latched":
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth or (OFFLINE_DEPTH if offline else LATCHED_DEPTH),
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    if offline:
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth or OFFLINE_DEPTH,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    if kind == "sensor":
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth or LIVE_SENSOR_DEPTH,
                          reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
    if kind == "reliable":
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth or LIVE_RELIABLE_DEPTH,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    raise ValueError(f"unknown QoS kind {kind!r}")


def qos_kind_of(topic_name: str, default: T.QosKind = "reliable") -> T.QosKind:
    """The QoS kind of a reisom topic name, ``default`` for topics reisom does not define."""
    try:
        return T.by_name(topic_name).qos
    except KeyError:
        return default


def rclpy_type(typename: str) -> type:
    """The rclpy message class of ``pkg/msg/Name`` (or ``pkg/srv/Name``); InputError naming what to install."""
    parts = typename.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        raise InputError(f"not a ROS type name: {typename!r} (expected pkg/msg/Name)")
    pkg, kind, name = parts
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise InputError(f"message type {typename} is not installed for rclpy (no Python package {pkg}.{kind} "
                         f"with {name}); install its interface package into this environment") from None


def _stamp_ns_of(msg: Any) -> int | None:
    header = getattr(msg, "header", None)
    if header is None or not hasattr(header, "stamp"):
        return None
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


class RawPublisher:
    """A publisher of CDR bytes for one topic; ``publish_msg`` serializes a rosbags message first."""

    def __init__(self, node: "ReisomNode", topic: str, typename: str, qos: QoSProfile) -> None:
        self.topic = topic
        self.typename = typename
        self._pub = node.create_publisher(rclpy_type(typename), topic, qos)

    def publish_raw(self, raw: bytes) -> None:
        self._pub.publish(raw)

    def publish_msg(self, msg: Any) -> None:
        self._pub.publish(cdr.serialize(msg, self.typename))

    def subscription_count(self) -> int:
        return self._pub.get_subscription_count()

    def wait_for_all_acked(self, timeout_s: float) -> bool:
        from rclpy.duration import Duration

        return self._pub.wait_for_all_acked(Duration(seconds=timeout_s))

    @property
    def handle(self):  # the rclpy publisher
        return self._pub


class ReisomNode(Node):
    """Base class of the reisom nodes: described parameters, raw CDR helpers, and failure reporting.

    A failure inside a callback (a ``ReisomError`` from the core, or a bug) is logged with the node's name, kept
    in ``fatal_error``, and ends the node's process with a non-zero exit (``run_node``); callers running several
    nodes in one process check ``fatal_error`` instead.
    """

    def __init__(self, name: str, *, context: Context | None = None, parameters: dict[str, Any] | None = None,
                 namespace: str | None = None, cli_args: list[str] | None = None) -> None:
        # an empty list has no ROS type (rclpy would guess a byte array): it means the declared empty default
        global nodes_created
        nodes_created += 1
        overrides = [Parameter(k, value=_param_value(v)) for k, v in (parameters or {}).items()
                     if not (isinstance(v, (list, tuple)) and len(v) == 0)]
        super().__init__(name, context=context, namespace=namespace, parameter_overrides=overrides,
                         cli_args=cli_args)
        self.fatal_error: str | None = None
        self.raw_publishers: dict[str, RawPublisher] = {}  # topic -> this node's first publisher of it
        self.done = threading.Event()  # set by nodes that finish on their own (player, optimizer after a run)
        self._shutdown_on_fatal = False
        self.offline = bool(self.declare("offline", False,
                                         "process every message: reliable QoS and deep queues on every topic "
                                         "(set by reisom reconstruct/perceive; live use keeps it false)"))

    # --- parameters ---------------------------------------------------------------------------------------------
    def declare(self, name: str, default: Any, description: str, *, read_only: bool = False) -> Any:
        """Declare a parameter with a description (shown by ``ros2 param describe``) and return its value."""
        descriptor = ParameterDescriptor(description=description, read_only=read_only)
        if isinstance(default, (list, tuple)) and not default:
            # an empty list has no element type for ROS: declare it as a string array
            value = self.declare_parameter(name, Parameter.Type.STRING_ARRAY, descriptor).value
            return list(value) if value is not None else []
        value = self.declare_parameter(name, _param_value(default), descriptor).value
        return list(value) if isinstance(value, (list, tuple)) else value

    # --- raw CDR publish / subscribe ------------------------------------------------------------------------------
    def qos(self, topic: str | T.Topic, kind: T.QosKind | None = None) -> QoSProfile:
        name = topic.name if isinstance(topic, T.Topic) else topic
        return qos_for(kind or qos_kind_of(name), offline=self.offline)

    def raw_publisher(self, topic: str | T.Topic, typename: str | None = None,
                      kind: T.QosKind | None = None) -> RawPublisher:
        name, typename = _name_and_type(topic, typename)
        pub = RawPublisher(self, name, typename, self.qos(name, kind))
        self.raw_publishers.setdefault(name, pub)
        return pub

    def raw_subscription(self, topic: str | T.Topic, callback: Callable[[bytes], None], typename: str | None = None,
                         kind: T.QosKind | None = None):
        """Subscribe to CDR bytes; exceptions in ``callback`` become this node's failure (see ``fail``)."""
        name, typename = _name_and_type(topic, typename)
        return self.create_subscription(rclpy_type(typename), name, self.guarded(callback, f"topic {name}"),
                                        self.qos(name, kind), raw=True)

    def msg_subscription(self, topic: str | T.Topic, callback: Callable[[Any], None], typename: str | None = None,
                         kind: T.QosKind | None = None):
        """Subscribe and decode each message to a rosbags object (reisom_core.io.cdr) before ``callback``."""
        name, typename = _name_and_type(topic, typename)

        def on_raw(raw: bytes) -> None:
            callback(cdr.deserialize(raw, typename, where=f"topic {name}"))

        return self.raw_subscription(name, on_raw, typename, kind)

    # --- failures ---------------------------------------------------------------------------------------------
    def guarded(self, fn: Callable[..., None], where: str) -> Callable[..., None]:
        """``fn`` with exceptions turned into this node's failure instead of killing the executor (its return value
        passes through; None after a failure)."""

        def wrapper(*args: Any) -> Any:
            if self.fatal_error is not None:
                return None
            try:
                return fn(*args)
            except ReisomError as exc:
                self.fail(f"{where}: {exc}")
            except Exception:  # a bug: keep the traceback, but still fail cleanly
                self.fail(f"{where}: unexpected error:\n{traceback.format_exc()}")

        return wrapper

    def settle(self, spin_once: Callable[[float], None]) -> None:
        """Take what was already delivered before the node stops: called once, after the node stopped (``done``,
        a stop signal the node handles) and before ``finish()``, while its context is still up; ``spin_once(t)``
        runs at most one ready callback, waiting up to ``t`` s. Default: nothing (the recorder drains its
        subscriptions here, so messages a publisher already saw acknowledged are not lost)."""
        return None

    def finish(self) -> object:
        """Work to do on a clean shutdown (the recorder writes its bag here); runs before the node is destroyed."""
        return None

    def fail(self, message: str) -> None:
        """Record a fatal error (first one wins), log it, and stop this node's process when it runs alone."""
        if self.fatal_error is None:
            self.fatal_error = f"node {self.get_name()}: {message}"
            self.get_logger().error(message)
        self.done.set()
        if self._shutdown_on_fatal:
            self.context.try_shutdown()


def parse_counts(items: list[str], where: str) -> dict[str, int]:
    """``["/topic=2", ...]`` -> {topic: count}."""
    out: dict[str, int] = {}
    for item in items:
        name, _, count = item.partition("=")
        try:
            out[name.strip()] = int(count) if count else 1
        except ValueError:
            raise InputError(f"{where}: {item!r} is not TOPIC=COUNT") from None
    return out


def wait_for_matched(publishers: dict[str, RawPublisher], counts: dict[str, int], timeout_s: float,
                     stop: Callable[[], bool] = lambda: False) -> dict[str, str]:
    """Wait until each publisher of ``counts``' topics has matched that many subscriptions (DDS discovery is
    asynchronous: a VOLATILE message published before a subscription matched is never delivered to it).

    Returns {} once matched, else {topic: "has N/M"} of the topics still lacking at ``timeout_s`` or ``stop()``.
    Topics this node does not publish are ignored."""
    deadline = time.monotonic() + timeout_s
    while True:
        lacking = {t: f"has {publishers[t].subscription_count()}/{n}" for t, n in counts.items()
                   if t in publishers and publishers[t].subscription_count() < n}
        if not lacking or time.monotonic() > deadline or stop():
            return lacking
        time.sleep(0.02)


def _name_and_type(topic: str | T.Topic, typename: str | None) -> tuple[str, str]:
    if isinstance(topic, T.Topic):
        return topic.name, typename or topic.msgtype
    if typename is None:
        try:
            typename = T.by_name(topic).msgtype
        except KeyError:
            raise InputError(f"topic {topic}: not a reisom topic, give its message type") from None
    return topic, typename


def _param_value(v: Any) -> Any:
    if isinstance(v, tuple):
        return list(v)
    return v


def run_node(node_factory: Callable[..., ReisomNode], args: Sequence[str] | None = None,
             on_tick: Callable[[ReisomNode], None] | None = None, domain_id: int | None = None) -> int:
    """Run one node in its own process until Ctrl-C, shutdown, or the node finishes/fails.

    ``args`` are ROS command line arguments (``--ros-args --params-file FILE -p name:=value``); ``on_tick(node)``
    runs about ten times a second (progress bars). Returns the exit code: 0 on a clean end, 1 when the node failed
    (the error was logged), 130 on Ctrl-C.
    """
    ensure_loopback()
    argv = list(sys.argv if args is None else ["reisom_node", *args])
    context = Context()
    rclpy.init(args=argv, context=context, **({} if domain_id is None else {"domain_id": domain_id}))
    node: ReisomNode | None = None
    executor: SingleThreadedExecutor | None = None
    code = 0
    try:
        node = node_factory(context=context)
        node._shutdown_on_fatal = True
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        while context.ok() and not node.done.is_set():
            executor.spin_once(timeout_sec=0.1)
            if on_tick is not None:
                on_tick(node)
        code = 1 if node.fatal_error else 0
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 1 if (node is not None and node.fatal_error) else 130
    except ReisomError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            if not node.fatal_error:
                try:
                    if executor is not None and context.ok():
                        node.settle(lambda timeout_s: executor.spin_once(timeout_sec=timeout_s))
                    node.finish()
                except ReisomError as exc:
                    node.fatal_error = f"node {node.get_name()}: {exc}"
                    code = 1
            if node.fatal_error:
                print(f"error: {node.fatal_error}", file=sys.stderr)
            node.destroy_node()
        context.try_shutdown()
    return code


def main_for(node_cls: type[ReisomNode]) -> Callable[[Sequence[str] | None], None]:
    """A console-script ``main(args=None)`` for ``node_cls`` (as ``ros2 run reisom_nodes <node>`` calls it)."""

    def main(args: Sequence[str] | None = None) -> None:
        sys.exit(run_node(node_cls, args))

    return main
