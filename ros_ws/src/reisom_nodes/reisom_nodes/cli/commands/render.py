"""``reisom render RESULT_DIR --out DIR``: overlay video + stills and free-view figures of a reconstruction."""

from __future__ import annotations

import argparse

NAME = "render"
HELP = "render the pictures of a result directory: overlay video on the input frames and free-view figures"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("result_dir", help="the --out directory of `reisom reconstruct`")
    parser.add_argument("--bag", help="input bag with the camera frames (default RESULT_DIR/result.mcap)")
    parser.add_argument("--out", help="output folder (default RESULT_DIR/preview)")
    parser.add_argument("--fps", type=float, help="overlay video frame rate (default: from the stamps)")
    parser.add_argument("--gt", help="synthetic ground truth (gt.npz of `reisom synth`): also plot per-frame errors")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from reisom_core.viz import write_previews

    out = Path(args.out) if args.out else Path(args.result_dir) / "preview"
    for name, path in write_previews(args.result_dir, args.bag, out, fps=args.fps, gt_path=args.gt).items():
        print(f"{name}: {path}")
    return 0
