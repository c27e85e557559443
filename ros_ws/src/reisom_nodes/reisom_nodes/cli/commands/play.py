"""``reisom play BAG``: publish a bag's messages on the ROS graph (what ``ros2 bag play`` does)."""

from __future__ import annotations

import argparse

NAME = "play"
HELP = "publish an .mcap bag's messages at the recorded timing (or --rate x), then /reisom/end_of_sequence"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="an .mcap file (or a rosbag2 directory holding one)")
    parser.add_argument("--rate", type=float, default=1.0,
                        help="speed factor; 0 = as fast as possible (every subscriber gets every message: reliable "
                             "QoS with deep queues)")
    parser.add_argument("--topics", nargs="+", default=[], help="only these topics")
    parser.add_argument("--exclude", nargs="+", default=[], help="not these topics")
    parser.add_argument("--wait-for", nargs="+", default=[], metavar="TOPIC=N",
                        help="wait until TOPIC has N subscribers before playing")
    parser.add_argument("--delay", type=float, default=0.5, help="seconds to let subscribers discover us first")
    parser.add_argument("--no-end-marker", action="store_true", help="do not publish /reisom/end_of_sequence")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS domain (default: $ROS_DOMAIN_ID or 0)")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from reisom_nodes.node_base import run_node
    from reisom_nodes.player import PlayerNode

    bar = tqdm(desc="play", unit="msg", mininterval=0.5)

    def progress(done: int, total: int) -> None:
        if bar.total != total:
            bar.total = total
        bar.update(done - bar.n)

    params = {"bag": args.bag, "rate": float(args.rate), "topics": args.topics, "exclude_topics": args.exclude,
              "wait_for_subscribers": args.wait_for, "start_delay_s": float(args.delay),
              "end_of_sequence": not args.no_end_marker, "offline": args.rate == 0}
    try:
        code = run_node(lambda context: PlayerNode(context=context, parameters=params, progress=progress), [],
                        domain_id=args.domain_id)
    finally:
        bar.close()
    return code
