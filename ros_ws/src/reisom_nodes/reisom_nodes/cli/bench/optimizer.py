"""``reisom bench optimizer``: reconstruct's wall time, steps/s, losses and metrics, early-stopped vs full budget."""

from __future__ import annotations

import argparse

NAME = "optimizer"
HELP = "time reconstruct on synthetic 52/133-frame sequences, default vs the paper's full step budget"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", default=None, help="write the report as JSON to this file")
    parser.add_argument("--frames", default="52,133", help="comma-separated sequence lengths")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch intra-op threads (1: on this 2-core machine 2 threads were 2-3x slower, contending "
                             "with the second core's other work)")
    parser.add_argument("--no-full-budget", action="store_true", help="skip the 8000 + 2000 step runs")
    parser.add_argument("--seed", type=int, default=0, help="synthetic sequence seed")
    parser.add_argument("--config", default=None, help="ReconstructConfig YAML")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="ReconstructConfig override, e.g. interaction.lr=0.01 (repeatable)")


def run(args: argparse.Namespace) -> int:
    from reisom_core.bench.optimizer import OptimizerBenchConfig, format_table, run_optimizer_benchmark
    from reisom_core.configio import load_yaml
    from reisom_core.errors import ConfigError
    from reisom_core.optim import ReconstructConfig

    try:
        frames = tuple(int(f) for f in args.frames.split(",") if f.strip())
    except ValueError as exc:
        raise ConfigError(f"--frames {args.frames!r}: expected comma-separated integers") from exc
    cfg = OptimizerBenchConfig(frames=frames, full_budget=not args.no_full_budget, threads=args.threads,
                               seed=args.seed, reconstruct=load_yaml(ReconstructConfig, args.config, args.set))
    report = run_optimizer_benchmark(cfg, log=lambda s: print(s, flush=True))
    print(format_table(report))
    if args.json:
        from reisom_core.io.atomic import atomic_write_json

        print(f"wrote {atomic_write_json(args.json, report)}")
    return 0
