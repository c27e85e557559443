"""``reisom topics list|echo|hz``: the ros2 topic tools reisom needs, without ros2cli."""

from __future__ import annotations

import argparse

NAME = "topics"
HELP = "list the graph's topics, print a topic's messages (echo) or measure its rate (hz)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION")
    sub.required = True
    p = sub.add_parser("list", help="topic names and types")
    p.add_argument("--wait", type=float, default=1.5, help="seconds of discovery before listing")
    p = sub.add_parser("echo", help="print the messages of a topic")
    p.add_argument("topic")
    p.add_argument("--count", type=int, default=0, help="stop after N messages (0: Ctrl-C)")
    p = sub.add_parser("hz", help="print the rate of a topic every second")
    p.add_argument("topic")
    p.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0: Ctrl-C)")
    p.add_argument("--window", type=int, default=100, help="messages averaged")
    for p in sub.choices.values():
        p.add_argument("--domain-id", type=int, default=None, help="ROS domain (default: $ROS_DOMAIN_ID or 0)")


def run(args: argparse.Namespace) -> int:
    from reisom_nodes import topic_tools

    if args.action == "list":
        for name, types in topic_tools.list_topics(args.wait, args.domain_id):
            print(f"{name} [{types}]")
    elif args.action == "echo":
        topic_tools.echo(args.topic, args.count, domain_id=args.domain_id)
    else:
        topic_tools.hz(args.topic, args.duration, args.window, domain_id=args.domain_id)
    return 0
