"""``reisom bench accuracy``: the paper's comparison and ablation tables on synthetic ground truth."""

from __future__ import annotations

import argparse

NAME = "accuracy"
HELP = "run reconstruct on synthetic dexycb/hoi4d-like sequences and write results.json + tables.md"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--suite", choices=["quick", "full"], default="quick",
                        help="quick: 2 sequences per preset (minutes); full: 120 per preset like the paper (hours)")
    parser.add_argument("--out", required=True, help="output directory (results.json, tables.md)")
    parser.add_argument("--sequences", type=int, default=None, help="override the sequences per preset")
    parser.add_argument("--ablation-sequences", type=int, default=None,
                        help="override how many dexycb sequences also run the 7 ablation rows")
    parser.add_argument("--presets", default="dexycb,hoi4d", help="comma-separated presets")
    parser.add_argument("--size", default="320x240", help="rendered image size WxH")


def run(args: argparse.Namespace) -> int:
    from reisom_core.bench.accuracy import AccuracyConfig, run_accuracy, tables_markdown, write_outputs
    from reisom_core.errors import ConfigError

    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError as exc:
        raise ConfigError(f"--size {args.size!r}: expected WxH") from exc
    config = AccuracyConfig(suite=args.suite, presets=tuple(p for p in args.presets.split(",") if p),
                            sequences=args.sequences, ablation_sequences=args.ablation_sequences, width=width,
                            height=height)
    results = run_accuracy(config, log=lambda s: print(s, flush=True))
    json_path, md_path = write_outputs(args.out, results)
    print(tables_markdown(results))
    print(f"wrote {json_path} and {md_path} ({results['total_s']:.0f} s)")
    return 0
