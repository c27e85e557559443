"""``reisom perceive SRC --out PERCEPTION.mcap``: run only the perception nodes on a bag and record their
topics (with the camera calibration and images), e.g. on a GPU machine, for ``reisom reconstruct`` anywhere."""

from __future__ import annotations

import argparse
import logging

NAME = "perceive"
HELP = "run the perception nodes (mask, scene, object model, object pose, hand) on a bag, record their topics"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from reisom_nodes.cli.source_args import add_source_arguments

    add_source_arguments(parser, "a reisom bag with the raw camera topics (RGB, depth, CameraInfo, prompt) or any "
                                 "recording `reisom import` reads (imported first)")
    parser.add_argument("--out", required=True, help="the perception bag to write (atomically)")
    parser.add_argument("--backend", default="cpu", help="cpu, foundation, or stage=choice,... "
                                                          "(stages: mask, scene, object_model, pose, hand)")
    parser.add_argument("--perception-config", default=None, help="PerceptionConfig YAML")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="PerceptionConfig override, e.g. --set object_model.fusion.frames=6 (repeatable)")
    parser.add_argument("--stages", default="", help="only these stages (comma list of node kinds: mask, scene, "
                                                     "object_model, object_pose, hand; default all)")
    parser.add_argument("--mode", choices=["auto", "processes", "in_process"], default="auto",
                        help="auto: all nodes in this process when only the optimizer runs, else one per node")
    parser.add_argument("--in-process", action="store_true", help="same as --mode in_process")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS domain (default: a private one)")
    parser.add_argument("--timeout", type=float, default=3600.0)
    parser.add_argument("--overwrite", action="store_true")


def run(args: argparse.Namespace) -> int:
    from reisom_nodes.graph import raise_on_sigterm

    raise_on_sigterm()  # SIGTERM stops the run as Ctrl-C does (nodes stopped, staging removed)
    from reisom_nodes.offline import OfflineOptions, perceive_offline
    from reisom_nodes.perception_params import stage_parameters

    logging.basicConfig(level=logging.INFO, format="%(message)s")
    stages = tuple(s for s in args.stages.split(",") if s) or None
    options = OfflineOptions(mode="in_process" if args.in_process else args.mode, domain_id=args.domain_id,
                             stage_parameters=stage_parameters(args.backend, args.perception_config, args.overrides),
                             timeout_s=args.timeout, overwrite=args.overwrite)
    from reisom_nodes.cli.source_args import prepare_input

    run_ = perceive_offline(args.input, args.out, options, stages, prepare=lambda tmp: prepare_input(args, tmp))
    print(f"reisom perceive: {run_.frames} frames -> {args.out} ({', '.join(run_.plan.run)}); graph "
          f"{run_.seconds.get('graph', 0):.1f} s ({run_.mode})")
    return 0
