"""``reisom evaluate``: score a reconstruction result directory against a synthetic sequence's gt.npz."""

from __future__ import annotations

import argparse

NAME = "evaluate"
HELP = "compute the paper's metrics of a result directory (and of its raw hand input) against gt.npz"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("result_dir", help="the --out directory of reisom reconstruct (trajectory.npz, summary.json)")
    parser.add_argument("--gt", required=True, help="gt.npz written by reisom synth")
    parser.add_argument("--json", default=None, help='write {"input": {...}, "dagger": {...}, "reisom": {...}} here (NaN = not defined -> null)')
    parser.add_argument("--align", choices=["object", "camera"], default="object",
                        help="how the result's world is matched to the ground truth's (frame 0 object or camera)")


def run(args: argparse.Namespace) -> int:
    from reisom_core.io.atomic import atomic_write_json
    from reisom_core.evaluation import evaluate_result_dir, format_table, json_safe

    rows = evaluate_result_dir(args.result_dir, args.gt, align=args.align)
    print(format_table(rows))
    if args.json:
        atomic_write_json(args.json, json_safe(rows))
        print(f"wrote {args.json}")
    return 0
