"""``reisom record -o OUT.mcap [TOPIC ...]``: record topics of the ROS graph into one .mcap (``ros2 bag record``)."""

from __future__ import annotations

import argparse
import time

NAME = "record"
HELP = ("record topics (default: every topic discovered) into an .mcap, written as they arrive (a kill loses at "
        "most the last second); Ctrl-C or SIGTERM finishes the file")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("topics", nargs="*", help="TOPIC or TOPIC:pkg/msg/Type (reisom topics need no type); "
                                                  "none: every topic discovered")
    parser.add_argument("-o", "--output", required=True, help="the .mcap to write (must not exist)")
    parser.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0: Ctrl-C)")
    parser.add_argument("--max-messages", type=int, default=0, help="stop after this many messages")
    parser.add_argument("--header-stamps", action="store_true",
                        help="bag time = each message's header stamp (default: arrival time)")
    parser.add_argument("--reliable", action="store_true",
                        help="subscribe reliable with deep queues (lossless when the publishers are reliable)")
    parser.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd")
    parser.add_argument("--flush-period", type=float, default=1.0,
                        help="close the chunk in progress and write it to disk at least this often (s): the most a "
                             "SIGKILL or a crash can lose")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS domain (default: $ROS_DOMAIN_ID or 0)")


def run(args: argparse.Namespace) -> int:
    from reisom_nodes.recorder import RecorderNode, run_recorder

    params = {"output": args.output, "topics": list(args.topics), "max_messages": int(args.max_messages),
              "stamp_source": "header" if args.header_stamps else "receive", "compression": args.compression,
              "offline": bool(args.reliable),
              "flush_period_s": float(args.flush_period)}
    t0 = time.monotonic()

    def tick(node) -> None:
        if args.duration and time.monotonic() - t0 >= args.duration:
            node.done.set()

    print(f"reisom record: recording {' '.join(args.topics) or 'every topic'} into {args.output} "
          f"({'for %.0f s' % args.duration if args.duration else 'Ctrl-C or SIGTERM stops'})", flush=True)
    code = run_recorder(lambda context: RecorderNode(context=context, parameters=params), [], on_tick=tick,
                        domain_id=args.domain_id)
    return 0 if code == 130 else code
