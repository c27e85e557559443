"""``reisom bench real``: the CPU pipeline on the real DexYCB sequence in shared/data (4 static RGB-D views, full
ground truth, the paper's metrics per view and mean, beside the paper's figures) and the hand stage on the real
hand images with 3D ground truth (fitted hand vs raw MediaPipe, frames/s)."""

from __future__ import annotations

import argparse

NAME = "real"
HELP = "real DexYCB views (paper's metrics, raw CPU hand input vs reisom) + real hand images (fitted vs raw)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--views", default="", help="comma-separated DexYCB camera serials (default: every view)")
    parser.add_argument("--frames", type=int, default=None, help="first N frames of each view (default: all)")
    parser.add_argument("--no-dexycb", action="store_true", help="skip the DexYCB sequence")
    parser.add_argument("--hand-stage-only", action="store_true",
                        help="DexYCB: the CPU hand stage alone per view (orientation and per-joint errors; no "
                             "object stages, no reconstruct)")
    parser.add_argument("--hand-oracle", default="", metavar="WHAT",
                        help="with --hand-stage-only, a diagnosis: refit each scored detection with ground truth in "
                             "place of MediaPipe's 'keypoints', 'relative3d' or both ('keypoints,relative3d')")
    parser.add_argument("--no-hand-images", action="store_true", help="skip the hand images and the fps figure")
    parser.add_argument("--perception-set", action="append", default=[], metavar="KEY=VALUE",
                        help="PerceptionConfig override (repeatable), e.g. hand.side=right")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="ReconstructConfig override (repeatable)")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--json", default=None, help="also write every figure (per frame too) to this JSON file")


def run(args: argparse.Namespace) -> int:
    from reisom_core.bench.real import RealBenchConfig, format_report, run_real_benchmark

    cfg = RealBenchConfig(views=tuple(v for v in args.views.split(",") if v), max_frames=args.frames,
                          hand_images=not args.no_hand_images, dexycb=not args.no_dexycb,
                          hand_stage_only=args.hand_stage_only, hand_oracle=args.hand_oracle,
                          perception_overrides=list(args.perception_set), reconstruct_overrides=list(args.overrides),
                          num_threads=args.threads)
    report = run_real_benchmark(cfg, log=lambda s: print(s, flush=True))
    print(format_report(report))
    if args.json:
        from reisom_core.bench.real import json_ready
        from reisom_core.io.atomic import atomic_write_json

        print(f"wrote {atomic_write_json(args.json, json_ready(report))}")
    return 0
