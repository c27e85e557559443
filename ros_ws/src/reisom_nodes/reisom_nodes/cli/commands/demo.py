"""``reisom demo``: reconstruct the embedded sample bag (bags/) through the node graph into out/demo/ and, when the
sample comes with ground truth, print the evaluation table."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "demo"
HELP = "reconstruct the sample bag in bags/ into out/demo/ and show where the outputs are (and the metrics)"


def _bags_dir() -> Path:
    here = Path.cwd() / "bags"
    if here.is_dir() and any(here.glob("*.mcap")):
        return here
    import reisom_core

    return Path(reisom_core.__file__).resolve().parents[1] / "bags"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bag", default=None, help="the sample bag (default: bags/sample.mcap or the first "
                                                    "bags/*.mcap)")
    parser.add_argument("--out", default="out/demo", help="result directory (replaced)")
    parser.add_argument("--mode", choices=["auto", "processes", "in_process"], default="auto",
                        help="auto: all nodes in this process when only the optimizer runs, else one per node")
    parser.add_argument("--in-process", action="store_true", help="same as --mode in_process")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="ReconstructConfig override (repeatable)")


def run(args: argparse.Namespace) -> int:
    from reisom_core.configio import load_yaml, to_dict
    from reisom_core.errors import InputError
    from reisom_core.optim import ReconstructConfig

    from reisom_nodes.offline import OfflineOptions, reconstruct_offline

    bags = _bags_dir()
    if args.bag:
        bag = Path(args.bag)
    else:
        candidates = [bags / "sample.mcap"] if (bags / "sample.mcap").is_file() else sorted(bags.glob("*.mcap"))
        if not candidates:
            raise InputError(f"no sample bag in {bags} (make one with: reisom synth --out DIR, then copy "
                             "DIR/input.mcap to bags/sample.mcap), or pass --bag")
        bag = candidates[0]
    config = load_yaml(ReconstructConfig, None, args.overrides)
    print(f"reisom demo: reconstructing {bag} through the ROS 2 node graph into {args.out}/", flush=True)
    options = OfflineOptions(mode="in_process" if args.in_process else args.mode, overwrite=True,
                             optimizer_parameters={"overrides": list(args.overrides)}, quality=config.quality)
    run_ = reconstruct_offline(bag, args.out, options, to_dict(config))
    out = Path(args.out)
    print(f"\n{run_.plan.describe()}; {run_.frames} frames; graph {run_.seconds.get('graph', 0):.1f} s")
    print("outputs:")
    for path in sorted(p for p in out.rglob("*") if p.is_file()):
        print(f"  {path}")
    gt = next((p for p in (bag.with_suffix(".gt.npz"), bag.parent / f"{bag.stem}_gt.npz", bag.parent / "gt.npz")
               if p.is_file()), None)
    if gt is not None:
        try:
            from reisom_core.evaluation import evaluate_result_dir, format_table
        except ImportError:
            print(f"(ground truth {gt} found, but reisom_core.evaluation is not available)")
        else:
            print(f"\nevaluation against {gt}:\n")
            print(format_table(evaluate_result_dir(out, gt)))
    print(f"\nopen {out / 'result.mcap'} in Foxglove; previews in {out / 'preview'}/")
    if run_.quality is not None:
        print("\n".join(run_.quality.console_lines()))
        if not run_.quality.passed:
            from reisom_core.errors import PoorQualityError

            raise PoorQualityError(run_.quality.message())
    return 0
