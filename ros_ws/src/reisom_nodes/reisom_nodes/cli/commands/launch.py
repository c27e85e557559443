"""``reisom launch GRAPH.yaml``: start a graph of reisom nodes from a YAML description (what ``ros2 launch`` does).

GRAPH.yaml::

    mode: processes            # or in_process (one process, one executor)
    domain_id: 0               # optional
    camera: realsense          # optional: remap the camera topics onto a driver's layout (reisom, realsense, openni)
    remap: {/camera/color/image_raw: /my_cam/rgb}   # optional: more remappings, for every node
    nodes:
      - kind: player           # player, recorder, optimizer, mask, scene, object_model, object_pose, hand
        parameters: {bag: input.mcap, rate: 1.0}
      - kind: optimizer
        parameters: {hand_model: auto}
"""

from __future__ import annotations

import argparse

NAME = "launch"
HELP = "start the nodes of a YAML graph description (one process per node or all in one); Ctrl-C stops them"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("graph", help="YAML graph description (mode, domain_id, nodes: [{kind, name, parameters}])")
    parser.add_argument("--in-process", action="store_true", help="run every node in this process")
    parser.add_argument("--domain-id", type=int, default=None, help="override the file's domain_id")
    parser.add_argument("--camera", default=None, metavar="LAYOUT",
                        help="the camera driver's topic layout: reisom (default), realsense (realsense2_camera with "
                             "align_depth.enable:=true), openni (/camera/rgb, /camera/depth_registered)")
    parser.add_argument("--remap", action="append", default=[], metavar="FROM:=TO",
                        help="remap a topic for every node (repeatable), e.g. "
                             "/camera/color/image_raw:=/my_cam/image")


def run(args: argparse.Namespace) -> int:
    from reisom_nodes.graph import load_graph_file, run_graph

    from reisom_core.errors import ConfigError

    from reisom_nodes.graph import camera_remaps

    specs, mode, domain = load_graph_file(args.graph)
    extra = camera_remaps(args.camera, "--camera") if args.camera else {}
    for item in args.remap:
        src, sep, dst = item.partition(":=")
        if not sep or not src.startswith("/") or not dst.startswith("/"):
            raise ConfigError(f"--remap {item!r}: expected /from:=/to")
        extra[src] = dst
    for spec in specs:
        spec.remap.update(extra)
    mode = "in_process" if args.in_process else (mode or "processes")
    return run_graph(specs, mode, args.domain_id if args.domain_id is not None else domain)
