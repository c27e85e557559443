"""``reisom info BAG``: what ``ros2 bag info`` shows, for .mcap bags (no rosbag2 needed).

A bag without summary (a recording that was killed) is read by scanning it from the start: the command shows what
is readable, says what was lost and exits 2; ``--repair`` writes the readable part as a finished bag."""

from __future__ import annotations

import argparse
import json
import sys

NAME = "info"
HELP = "show a bag's size, duration, start/end, message count and per-topic type, count and rate"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="an .mcap file (or a rosbag2 directory holding one)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--no-verify", action="store_true",
                        help="skip the checksum pass over the whole file (faster on large bags)")
    parser.add_argument("--repair", action="store_true",
                        help="for an unfinished bag (no summary: its recorder was killed): write its readable "
                             "messages as a finished bag (to --output, default: replace BAG once the copy is done)")
    parser.add_argument("-o", "--output", default="", help="where --repair writes the finished bag")


def _print(info: dict, as_json: bool) -> None:
    from reisom_core.io.bag_info import format_bag_info

    print(json.dumps(info, indent=2) if as_json else format_bag_info(info))


def run(args: argparse.Namespace) -> int:
    from reisom_core.errors import InputError
    from reisom_core.io.bag_info import bag_info
    from reisom_core.io.bag_recovery import repair_bag, scan_bag, scan_info

    try:
        info = bag_info(args.bag, verify=not args.no_verify)
    except InputError as exc:
        scan = scan_bag(args.bag)  # InputError itself when the file is missing or no mcap at all
        if scan.finished or scan.closed:
            raise  # complete but damaged (checksums, summary): not a recording cut short
        if args.repair:
            out = args.output or scan.path
            repair_bag(scan.path, out)
            print(f"reisom info: repaired {scan.path} -> {out}: kept {scan.message_count} messages in "
                  f"{scan.chunks} chunks, dropped {scan.lost_bytes} unreadable bytes at the end", file=sys.stderr)
            _print(bag_info(out), args.json)
            return 0
        _print(scan_info(scan), args.json)
        print(f"error: unfinished bag {scan.path}: no summary (its recorder was killed, or the file was truncated); "
              f"scanned from the start: {scan.message_count} messages readable in {scan.chunks} complete chunks, "
              f"{scan.lost_bytes} bytes at the end lost ({scan.stop_reason}); "
              f"`reisom info --repair {args.bag}` writes the readable part as a finished bag "
              f"(the strict reader said: {exc})", file=sys.stderr)
        return 2
    if args.repair:
        print(f"reisom info: {args.bag} is a finished bag; nothing to repair", file=sys.stderr)
    from reisom_core.io.summary_check import summary_problems

    problems = summary_problems(args.bag)  # the summary's statistics against the chunk index
    if args.json:
        info["summary_problems"] = problems
    _print(info, args.json)
    if problems:
        print(f"reisom info: the summary of {args.bag} disagrees with its index (tampered or damaged; the counts "
              "above are the summary's):\n  " + "\n  ".join(problems), file=sys.stderr)
        return 2
    return 0
