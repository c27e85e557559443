from glob import glob

from setuptools import find_packages, setup

package_name = "reisom_nodes"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["fastdds_profile.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*")),
        ("share/" + package_name + "/config", glob("config/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="reisom developers",
    maintainer_email="reisom@example.com",
    description="Thin rclpy nodes, bag player/recorder, launcher and the reisom CLI over reisom_core.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "reisom = reisom_nodes.cli.main:main",
            "player = reisom_nodes.player:main",
            "recorder = reisom_nodes.recorder:main",
            "mask_node = reisom_nodes.mask_node:main",
            "scene_node = reisom_nodes.scene_node:main",
            "object_model_node = reisom_nodes.object_model_node:main",
            "object_pose_node = reisom_nodes.object_pose_node:main",
            "hand_node = reisom_nodes.hand_node:main",
            "optimizer_node = reisom_nodes.optimizer_node:main",
        ],
    },
)
