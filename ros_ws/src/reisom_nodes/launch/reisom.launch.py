"""Standard ROS 2 launch file of the reisom graph (for users with a full ROS 2 Jazzy install: ``ros2 launch
reisom_nodes reisom.launch.py bag:=input.mcap``). Without ROS's launch tools, ``reisom launch GRAPH.yaml`` starts
the same nodes."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

NODES = ("mask_node", "scene_node", "object_model_node", "object_pose_node", "hand_node", "optimizer_node")


def generate_launch_description() -> LaunchDescription:
    params = os.path.join(get_package_share_directory("reisom_nodes"), "config", "reisom.yaml")
    bag = LaunchConfiguration("bag")
    actions = [
        DeclareLaunchArgument("bag", default_value="", description="an .mcap to play into the graph (empty: live)"),
        DeclareLaunchArgument("rate", default_value="1.0", description="playback rate (0: as fast as possible)"),
        DeclareLaunchArgument("params_file", default_value=params, description="node parameters (ROS params YAML)"),
        # loopback unless the user chose a discovery range
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE",
                               os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") or "LOCALHOST"),
    ]
    for executable in NODES:
        name = "reisom_" + executable.replace("_node", "")
        actions.append(Node(package="reisom_nodes", executable=executable, name=name, output="screen",
                            parameters=[LaunchConfiguration("params_file")]))
    actions.append(Node(package="reisom_nodes", executable="player", name="reisom_player", output="screen",
                        parameters=[{"bag": bag, "rate": LaunchConfiguration("rate")}],
                        condition=IfCondition(PythonExpression(["'", bag, "' != ''"]))))
    return LaunchDescription(actions)
