"""Node interfaces a ROS user relies on: valid package manifests, described parameters, the optimizer's
``~/reconstruct`` Trigger service (refusing when nothing is buffered) and the QoS of reisom topics."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

ROS_WS = Path(__file__).resolve().parents[2] / "ros_ws" / "src"


@pytest.mark.parametrize("package", ["reisom_msgs", "reisom_nodes", "tf2_msgs"])
def test_package_xml_is_valid_format_3(package):
    from catkin_pkg.package import parse_package

    pkg = parse_package(ROS_WS / package / "package.xml")  # validates (names, e-mails, dependencies)
    assert pkg.package_format == 3 and pkg.name == package
    if package != "reisom_nodes":
        assert "rosidl_interface_packages" in [g.name for g in pkg.member_of_groups]


def test_qos_profiles_follow_topic_kinds():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from reisom_core import topics as T
    from reisom_nodes.node_base import qos_for

    assert qos_for(T.RGB).reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos_for(T.HAND_ESTIMATES).reliability == ReliabilityPolicy.RELIABLE
    latched = qos_for(T.HAND_TRAJECTORY)
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL and latched.reliability == ReliabilityPolicy.RELIABLE
    offline = qos_for(T.RGB, offline=True)
    assert offline.reliability == ReliabilityPolicy.RELIABLE and offline.depth >= 1000


@pytest.mark.ros
def test_optimizer_parameters_and_trigger_service(rclpy_context):
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    from reisom_nodes.optimizer_node import OptimizerNode

    node = OptimizerNode(context=rclpy_context, parameters={"window_frames": 7, "overrides": ["interaction.steps=3"]})
    client_node = __import__("rclpy").create_node("test_client", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    executor.add_node(client_node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    try:
        assert node.window_frames == 7 and node.config.interaction.steps == 3
        for name in ("config_file", "window_frames", "hand_model", "offline", "eos_idle_timeout_s"):
            assert node.describe_parameter(name).description, name
        client = client_node.create_client(Trigger, "/reisom_optimizer/reconstruct")
        assert client.wait_for_service(timeout_sec=30)
        response = client.call(Trigger.Request(), timeout_sec=30)
        assert response is not None and not response.success and "no frames" in response.message
        assert node.fatal_error is None and node.runs == 0
    finally:
        executor.shutdown()
        spin.join(5)
        node.destroy_node()
        client_node.destroy_node()
