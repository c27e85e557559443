"""``reisom info BAG``: what ``ros2 bag info`` shows, for .mcap bags (no rosbag2 needed)."""

from __future__ import annotations

import argparse
import json

NAME = "info"
HELP = "show a bag's size, duration, start/end, message count and per-topic type, count and rate"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="an .mcap file (or a rosbag2 directory holding one)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--no-verify", action="store_true",
                        help="skip the checksum pass over the whole file (faster on large bags)")


def run(args: argparse.Namespace) -> int:
    from reisom_core.io.bag_info import bag_info, format_bag_info

    from reisom_core.io.summary_check import summary_problems

    info = bag_info(args.bag, verify=not args.no_verify)
    problems = summary_problems(args.bag)  # the summary's statistics against the chunk index
    if args.json:
        info["summary_problems"] = problems
    print(json.dumps(info, indent=2) if args.json else format_bag_info(info))
    if problems:
        import sys

        print(f"reisom info: the summary of {args.bag} disagrees with its index (tampered or damaged; the counts "
              "above are the summary's):\n  " + "\n  ".join(problems), file=sys.stderr)
        return 2
    return 0
