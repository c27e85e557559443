"""``reisom bench accuracy``: the paper's comparison and ablation tables on synthetic ground truth."""

from __future__ import annotations

import argparse

NAME = "accuracy"
HELP = "run reconstruct on synthetic dexycb/hoi4d-like sequences and write results.json + tables.md"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--suite", choices=["quick", "standard", "full"], default="quick",
                        help="quick: 2 sequences per preset (minutes); standard: 24 per preset, both hand-error "
                             "profiles, error budget on 6 (about 30 min on 2 idle cores); full: 120 per preset "
                             "like the paper (hours)")
    parser.add_argument("--out", required=True, help="output directory (results.json, tables.md)")
    parser.add_argument("--sequences", type=int, default=None, help="override the sequences per preset")
    parser.add_argument("--ablation-sequences", type=int, default=None,
                        help="override how many dexycb sequences also run the 7 ablation rows")
    parser.add_argument("--budget-sequences", type=int, default=None,
                        help="override how many sequences per preset also run the error budget's 4 oracles")
    parser.add_argument("--presets", default="dexycb,hoi4d", help="comma-separated presets (dexycb, hoi4d)")
    parser.add_argument("--profiles", default="paper,mild",
                        help="hand-error profiles: paper (calibrated to the paper's inputs), mild")
    parser.add_argument("--seed-base", type=int, default=None,
                        help="first seed (default: drawn fresh from [1e6, 1e9) and printed, so a run can be repeated)")
    parser.add_argument("--frames", type=int, default=None, help="shorten every sequence to this many frames")
    parser.add_argument("--size", default=None, help="rendered image size WxH (default: the suite's)")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (2 on a 2-core machine)")


def run(args: argparse.Namespace) -> int:
    from reisom_core.bench.accuracy import AccuracyConfig, run_accuracy, tables_markdown, write_outputs
    from reisom_core.errors import ConfigError

    width = height = None
    if args.size:
        try:
            width, height = (int(v) for v in args.size.lower().split("x"))
        except ValueError as exc:
            raise ConfigError(f"--size {args.size!r}: expected WxH") from exc
    config = AccuracyConfig(suite=args.suite, presets=tuple(p for p in args.presets.split(",") if p),
                            profiles=tuple(p for p in args.profiles.split(",") if p), sequences=args.sequences,
                            ablation_sequences=args.ablation_sequences, budget_sequences=args.budget_sequences,
                            seed_base=args.seed_base, frames=args.frames, width=width, height=height,
                            jobs=args.jobs)
    # results.json and tables.md are rewritten after every finished scene (marked partial until the end), so an
    # interrupted run leaves its per-sequence rows
    results = run_accuracy(config, log=lambda s: print(s, flush=True),
                           on_progress=lambda partial: write_outputs(args.out, partial))
    json_path, md_path = write_outputs(args.out, results)
    print(tables_markdown(results))
    print(f"wrote {json_path} and {md_path} ({results['total_s']:.0f} s)")
    return 0
