"""DDS discovery is asynchronous: a VOLATILE message published before a subscription matched never reaches it.
Offline, every stage therefore waits before its first frame until its outputs have matched the subscribers the
graph computed (downstream stages, the optimizer, the recorder, the player's pace); these tests show the wait
holds back until a late subscriber matched (and that without it the message is lost), and that the counts are
those of the graph's real subscribers."""

from __future__ import annotations

import threading
import time

import pytest

pytestmark = pytest.mark.ros


def _spin_until(executor, predicate, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not predicate():
        executor.spin_once(timeout_sec=0.05)


def test_a_first_message_reaches_a_late_subscriber_only_when_its_match_is_awaited(rclpy_context, ros_domain_id):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from reisom_core.io import new_msg
    from reisom_nodes.node_base import ReisomNode, qos_for, wait_for_matched

    node = ReisomNode("matching_pub", context=rclpy_context, parameters={"offline": True})
    pubs = {name: node.raw_publisher(name, "std_msgs/msg/String") for name in ("/match_waited", "/match_not")}
    assert node.raw_publishers == pubs
    # nobody subscribes yet: the wait gives up at its timeout and names what it lacks
    assert wait_for_matched(node.raw_publishers, {"/match_waited": 1}, 0.2) == {"/match_waited": "has 0/1"}

    late = Context()  # a second participant (another stage's process), joining while the publisher waits
    rclpy.init(context=late, domain_id=ros_domain_id)
    got: dict[str, list[str]] = {"/match_waited": [], "/match_not": []}
    joined: list = []
    joining = threading.Event()

    def join_later() -> None:
        time.sleep(1.0)
        joining.set()
        sub_node = rclpy.create_node("matching_sub", context=late)
        for name in got:
            sub_node.create_subscription(String, name, lambda m, n=name: got[n].append(m.data),
                                         qos_for("reliable", offline=True))
        joined.append(sub_node)

    try:
        thread = threading.Thread(target=join_later)
        thread.start()
        # published at once, before the late subscriber exists: lost to it
        pubs["/match_not"].publish_msg(new_msg("std_msgs/msg/String", data="early"))
        assert wait_for_matched(node.raw_publishers, {"/match_waited": 1}, 60.0) == {}
        assert joining.is_set()  # it held back until the subscriber joined
        pubs["/match_waited"].publish_msg(new_msg("std_msgs/msg/String", data="first"))
        thread.join()
        executor = SingleThreadedExecutor(context=late)
        executor.add_node(joined[0])
        _spin_until(executor, lambda: got["/match_waited"], 30.0)
        _spin_until(executor, lambda: False, 1.0)  # time for the early one too, were it delivered
        assert got["/match_waited"] == ["first"]
        assert got["/match_not"] == []
    finally:
        late.try_shutdown()
        node.destroy_node()


def test_each_stage_awaits_the_graphs_real_subscribers_of_its_outputs():
    from reisom_core import topics as T
    from reisom_nodes.graph import NodeSpec
    from reisom_nodes.offline import RECORDED, _subscriber_counts

    off = {"offline": True}
    specs = [NodeSpec(k, parameters=dict(off)) for k in ("scene", "mask", "object_model", "object_pose", "hand")]
    specs.append(NodeSpec("optimizer", parameters=dict(off)))
    pace = [T.TF.name, T.OBJECT_MASK.name, T.OBJECT_POSE.name, T.HAND_ESTIMATES.name]
    counts = dict(c.split("=") for c in _subscriber_counts(specs, list(RECORDED), [
        T.TF.name, T.OBJECT_MASK.name, T.HAND_ESTIMATES.name, T.OBJECT_MODEL.name], pace))
    # the camera poses: the object model stage, the optimizer, the recorder and the player (pace)
    assert counts[T.TF.name] == "4"
    # the object mask: the object model and pose stages, the recorder, the player
    assert counts[T.OBJECT_MASK.name] == str(2 + (T.OBJECT_MASK.name in RECORDED) + 1)
    # the hands: the mask stage (it leaves them out of the object), the optimizer, the recorder, the player; the
    # pose stage takes them only when told (use_hands, silhouettes)
    assert counts[T.HAND_ESTIMATES.name] == str(2 + (T.HAND_ESTIMATES.name in RECORDED) + 1)
    # the object model (latched, not paced): the pose stage, the optimizer, the recorder
    assert counts[T.OBJECT_MODEL.name] == str(2 + (T.OBJECT_MODEL.name in RECORDED))
