"""``reisom launch GRAPH.yaml``: start a graph of reisom nodes from a YAML description (what ``ros2 launch`` does).

GRAPH.yaml::

    mode: processes            # or in_process (one process, one executor)
    domain_id: 0               # optional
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


def run(args: argparse.Namespace) -> int:
    from reisom_nodes.graph import load_graph_file, run_graph

    specs, mode, domain = load_graph_file(args.graph)
    mode = "in_process" if args.in_process else (mode or "processes")
    return run_graph(specs, mode, args.domain_id if args.domain_id is not None else domain)
