"""``reisom bench synth-hands``: synthetic raw RGB-D sequences through the CPU hand stage (MediaPipe + the fit):
detection rate on frames where the hand is visible and the fitted hand's error against ground truth, per
sequence and over fresh seeds."""

from __future__ import annotations

import argparse

NAME = "synth-hands"
HELP = "MediaPipe detection + fitted-hand accuracy on synthetic raw RGB-D sequences (fresh seeds)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", type=int, default=4, help="number of sequences")
    parser.add_argument("--seed-base", type=int, default=0, help="sequences use seeds BASE .. BASE + seeds - 1")
    parser.add_argument("--profile", default="dexycb", help="synth preset (views, frames, camera)")
    parser.add_argument("--frames", type=int, default=None, help="frames per sequence (default: the preset's)")
    parser.add_argument("--no-fit", action="store_true", help="MediaPipe's lifted keypoints, no hand-model fit")
    parser.add_argument("--no-forearm", action="store_true", help="render the hand without a forearm")
    parser.add_argument("--side", choices=("right", "left"), default="right", help="the rendered hand's side")
    parser.add_argument("--hand-set", action="append", default=[], metavar="KEY=VALUE",
                        help="MediaPipeHandConfig override (repeatable), e.g. handedness_fit_frames=0")
    parser.add_argument("--json", default=None, help="also write every figure to this JSON file")


def run(args: argparse.Namespace) -> int:
    from reisom_core.bench.real import json_ready
    from reisom_core.errors import InputError
    from reisom_core.perception.config import MediaPipeHandConfig
    from reisom_core.bench.synth_hands import SynthHandBenchConfig, format_report, run_synth_hand_benchmark

    import yaml

    over = {}
    for item in args.hand_set:
        key, sep, value = item.partition("=")
        if not sep:
            raise InputError(f"--hand-set {item!r}: expected KEY=VALUE")
        over[key.strip()] = yaml.safe_load(value)
    unknown = set(over) - set(MediaPipeHandConfig.__dataclass_fields__)
    if unknown:
        raise InputError(f"--hand-set: MediaPipeHandConfig has no field {sorted(unknown)}")
    cfg = SynthHandBenchConfig(seeds=args.seeds, seed_base=args.seed_base, profile=args.profile, frames=args.frames,
                               fit=not args.no_fit, forearm=not args.no_forearm, side=args.side, hand_overrides=over)
    rep = run_synth_hand_benchmark(cfg, log=lambda s: print(s, flush=True))
    print(format_report(rep))
    if args.json:
        from reisom_core.io.atomic import atomic_write_json

        print(f"wrote {atomic_write_json(args.json, json_ready(rep))}")
    return 0
