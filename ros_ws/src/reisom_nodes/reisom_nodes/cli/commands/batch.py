"""``reisom batch INPUTS... --out DIR``: reconstruct many recordings on Ray, resumably, into one dataset."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

NAME = "batch"
HELP = ("reconstruct many recordings (bags, videos, folders, RealSense bags or a CSV/JSONL manifest) on Ray into "
        "DIR/items/ID/, DIR/batch.json, a merged LeRobot dataset DIR/dataset/ and DIR/index.npz; a rerun skips "
        "finished items")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("inputs", nargs="+", help="recordings `reisom reconstruct` accepts, or manifests (.csv/.jsonl "
                                                  "with an 'input' column; see reisom_core.batch.items)")
    parser.add_argument("--out", required=True, help="batch directory (results, batch.json, dataset/, index.npz)")
    parser.add_argument("--workers", type=int, default=None,
                        help="items at once on the local Ray (default: CPU count / --cpus-per-item)")
    parser.add_argument("--address", default=None,
                        help="an existing Ray cluster: 'auto' or ray://HOST:PORT (default: a local Ray started here)")
    parser.add_argument("--engine", choices=["ray", "loop"], default="ray",
                        help="ray, or loop: the same items one after another in this process without Ray")
    parser.add_argument("--cpus-per-item", type=float, default=1.0, help="CPUs each item declares to Ray")
    parser.add_argument("--gpus-per-item", type=float, default=None,
                        help="GPUs each item declares (default: 1 when a computed stage uses a foundation model)")
    parser.add_argument("--retry", type=int, default=1,
                        help="extra attempts for failures that may be transient (a lost worker); input errors are "
                             "never retried")
    parser.add_argument("--timeout", type=float, default=3600.0, help="per-item limit in seconds")
    parser.add_argument("--config", default=None, help="ReconstructConfig YAML for every item")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="ReconstructConfig override for every item (repeatable; manifests add per-item ones)")
    parser.add_argument("--perception-config", default=None, help="PerceptionConfig YAML for computed stages")
    parser.add_argument("--backend", default="cpu", help="perception backends: cpu, foundation or stage=choice,...")
    parser.add_argument("--hand-model", default="auto", choices=["auto", "mano", "open"])
    parser.add_argument("--mano-dir", default="", help="folder with MANO_RIGHT.pkl / MANO_LEFT.pkl")
    parser.add_argument("--task", default=None, help="LeRobot task string of items without one in the manifest "
                                                     "(default: 'manipulate the object with the hand')")
    parser.add_argument("--robot", default=None, help="merged dataset with this robot hand's retargeted state/action")
    parser.add_argument("--urdf", default=None, help="merged dataset retargeted to this hand URDF")
    parser.add_argument("--no-merge", action="store_true", help="do not write DIR/dataset and DIR/index.npz")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from reisom_core.batch import format_table, load_items
    from reisom_core.configio import load_yaml
    from reisom_core.errors import InputError
    from reisom_core.export.export_result import ExportOptions
    from reisom_core.optim import ReconstructConfig

    from reisom_nodes.batch import DEFAULT_TASK, EXIT_PARTIAL, BatchOptions, run_batch
    from reisom_nodes.graph import raise_on_sigterm
    from reisom_nodes.perception_params import stage_parameters

    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    raise_on_sigterm()  # SIGTERM stops the batch as Ctrl-C does: running items cancelled, batch.json written
    load_yaml(ReconstructConfig, args.config, args.overrides)  # validate before starting anything
    stage_parameters(args.backend, args.perception_config)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if args.retry < 0:
        raise InputError(f"--retry must be >= 0, got {args.retry}")
    items = load_items(args.inputs)
    common: list[str] = ["--backend", args.backend, "--hand-model", args.hand_model, "--timeout", str(args.timeout)]
    files = []
    for flag, value in (("--config", args.config), ("--perception-config", args.perception_config),
                        ("--mano-dir", args.mano_dir)):
        if value:
            common += [flag, str(Path(value).resolve())]
            if flag != "--mano-dir":
                files.append(str(Path(value).resolve()))
    for override in args.overrides:
        common += ["--set", override]
    options = BatchOptions(workers=args.workers, address=args.address, engine=args.engine,
                           cpus_per_item=args.cpus_per_item, gpus_per_item=args.gpus_per_item, retry=args.retry,
                           reconstruct_args=common, config_files=files, timeout_s=args.timeout + 60.0,
                           task=args.task or DEFAULT_TASK,
                           export=ExportOptions(robot=args.robot, urdf=args.urdf, task=args.task or DEFAULT_TASK),
                           merge=not args.no_merge, progress=not args.no_progress, stop_on_sigterm=True)
    report = run_batch(items, args.out, options)
    print(format_table(report))
    for key in ("dataset", "index"):
        if key in report.outputs:
            print(f"{key}: {report.outputs[key]}")
    if "merge_error" in report.outputs:
        print(f"merged outputs not written: {report.outputs['merge_error']}")
    print(f"report: {Path(args.out) / 'batch.json'}")
    return 0 if len(report.ok) == len(report.items) else EXIT_PARTIAL
