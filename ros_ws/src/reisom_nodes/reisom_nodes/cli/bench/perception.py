"""``reisom bench perception``: per-stage accuracy and latency of the CPU perception backends (synthetic RGB-D)
and the hand stage on the real images and video in shared/data/real."""

from __future__ import annotations

import argparse
import json

NAME = "perception"
HELP = "per-stage perception accuracy/latency on synthetic sequences and real hand images/video"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=int, default=40, help="frames per synthetic sequence")
    parser.add_argument("--seeds", default="0", help="comma-separated synthetic seeds")
    parser.add_argument("--cameras", default="static,moving", help="synthetic camera kinds")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--no-real", action="store_true", help="skip the real images and video")
    parser.add_argument("--no-hands", action="store_true", help="skip the hand stage on synthetic sequences")
    parser.add_argument("--video-frames", type=int, default=None, help="limit the real video to this many frames")
    parser.add_argument("--json", default=None, help="also write the figures to this JSON file")


def run(args: argparse.Namespace) -> int:
    from reisom_core.bench.perception import run_perception_benchmark

    res = run_perception_benchmark(frames=args.frames, seeds=tuple(int(s) for s in args.seeds.split(",")),
                                   cameras=tuple(args.cameras.split(",")), width=args.width, height=args.height,
                                   real=not args.no_real, video_frames=args.video_frames,
                                   with_hands=not args.no_hands)
    if args.json:
        import os
        import tempfile

        d = os.path.dirname(os.path.abspath(args.json))
        fd, tmp = tempfile.mkstemp(dir=d, suffix=".json.tmp")
        with os.fdopen(fd, "w") as fh:
            json.dump(res, fh, indent=2, default=str)
        os.replace(tmp, args.json)
    return 0
