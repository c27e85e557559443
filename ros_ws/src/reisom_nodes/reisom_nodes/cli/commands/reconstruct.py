"""``reisom reconstruct SRC --out DIR``: the reconstruction through the real ROS 2 node graph."""

from __future__ import annotations

import argparse
import logging

NAME = "reconstruct"
HELP = "reconstruct a bag through the ROS 2 node graph into DIR (result.mcap, trajectory.npz, summary.json, preview/)"
EPILOG = """quality gates (reisom_core.quality.QualityConfig, --set quality.KEY=VALUE): hand coverage of the
interaction, object-track coverage, mask-hand overlap, contact pairs, posed mesh vs mask and sensor depth, wrist
speed, the hand stage's confidence in which hand it reconstructed. They are printed and written to summary.json
('quality'); per-frame validity goes to trajectory.npz (frame_valid, frame_flags).

exit codes:
  0    success (quality gates passed, or failed and accepted with --accept-poor)
  2    error: bad input, configuration, missing model or a failed stage; no result directory is written
  3    poor quality: the result is below the quality gates; DIR is written for inspection, its summary.json
       names each failed gate, and exports refuse it
  130  interrupted"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from reisom_nodes.cli.source_args import add_source_arguments

    add_source_arguments(parser, "a reisom bag (.mcap or rosbag2 folder; raw camera topics and/or recorded perception "
                                 "topics) or any recording `reisom import` reads (imported into DIR/input.mcap first)")
    parser.add_argument("--out", required=True, help="result directory (written atomically)")
    parser.add_argument("--config", default=None, help="ReconstructConfig YAML")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a ReconstructConfig value, e.g. --set interaction.steps=200 (repeatable)")
    parser.add_argument("--perception-config", default=None, help="PerceptionConfig YAML for computed stages")
    parser.add_argument("--backend", default="cpu",
                        help="perception backends of computed stages: cpu, foundation or stage=choice,...")
    parser.add_argument("--recompute", default="", help="stages to compute even if the bag has their topics "
                                                         "(comma list of mask, scene, object_model, object_pose, hand)")
    parser.add_argument("--mode", choices=["auto", "processes", "in_process"], default="auto",
                        help="auto: all nodes in this process when every perception stage is replayed from the bag, "
                             "else one process per node (stages run in parallel)")
    parser.add_argument("--in-process", action="store_true", help="same as --mode in_process")
    parser.add_argument("--hand-model", default="auto", choices=["auto", "mano", "open"])
    parser.add_argument("--mano-dir", default="", help="folder with MANO_RIGHT.pkl / MANO_LEFT.pkl")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS domain of the run (default: a private one, so a live graph is not disturbed)")
    parser.add_argument("--timeout", type=float, default=3600.0, help="give up after this many seconds")
    parser.add_argument("--overwrite", action="store_true", help="replace a non-empty output directory")
    parser.add_argument("--accept-partial", action="store_true",
                        help="when some frames never arrive (a stage dropped them), keep the reconstruction of the "
                             "others (exit 0, flagged in summary.json extra.completeness) instead of failing")
    parser.add_argument("--accept-poor", action="store_true",
                        help="accept a result below the quality gates (exit 0; flagged in summary.json, exports "
                             "take it)")


def run(args: argparse.Namespace) -> int:
    from reisom_nodes.graph import raise_on_sigterm

    raise_on_sigterm()  # SIGTERM stops the run as Ctrl-C does (nodes stopped, staging removed)
    from reisom_core.configio import load_yaml, to_dict
    from reisom_core.errors import PoorQualityError
    from reisom_core.optim import ReconstructConfig
    from reisom_core.optim.motion_prior import require_motion_prior

    from reisom_nodes.offline import OfflineOptions, reconstruct_offline
    from reisom_nodes.perception_params import stage_parameters

    logging.basicConfig(level=logging.INFO, format="%(message)s")
    config = load_yaml(ReconstructConfig, args.config, args.overrides)  # validate before starting anything
    require_motion_prior(config.motion_prior)  # a missing EgoAllo is said now, not after perception
    mano_dir = _checked_mano_dir(args.hand_model, args.mano_dir)
    options = OfflineOptions(
        mode="in_process" if args.in_process else args.mode, domain_id=args.domain_id,
        stage_parameters=stage_parameters(args.backend, args.perception_config),
        optimizer_parameters={"config_file": args.config or "", "overrides": list(args.overrides),
                              "hand_model": args.hand_model, "mano_dir": mano_dir},
        force_stages=tuple(s for s in args.recompute.split(",") if s), timeout_s=args.timeout,
        overwrite=args.overwrite, quality=config.quality, accept_poor=args.accept_poor,
        accept_partial=args.accept_partial)
    from reisom_nodes.cli.source_args import prepare_input

    prepared = []
    run_ = reconstruct_offline(args.input, args.out, options, to_dict(config),
                               prepare=lambda staging: prepared.append(prepare_input(args, staging)) or prepared[-1])
    done = (run_.report or {}).get("num_frames", 0)
    frames = f"{done} frames" if done == run_.frames else f"{done} of {run_.frames} frames (PARTIAL, accepted)"
    print(f"reisom reconstruct: {frames} -> {args.out}/ (result.mcap, trajectory.npz, summary.json"
          f"{', preview/' if __import__('pathlib').Path(args.out, 'preview').is_dir() else ''}); "
          f"{run_.plan.describe()}; graph {run_.seconds.get('graph', 0):.1f} s ({run_.mode})")
    gt = prepared[-1].extras.get("gt") if prepared else None
    if gt:
        from pathlib import Path

        print(f"ground truth: {Path(args.out) / Path(gt).name}; score with: reisom evaluate {args.out} --gt "
              f"{Path(args.out) / Path(gt).name} --align camera")
    report = run_.quality
    if report is not None:
        print("\n".join(report.console_lines()))
        if not report.passed and not report.accepted_poor:
            raise PoorQualityError(report.message())
    return 0


def _checked_mano_dir(kind: str, mano_dir: str) -> str:
    """Validate the MANO files before any node starts, and make the folder the one every step uses (the
    optimizer node, and the result files and previews written in this process): $REISOM_MANO_DIR is set to it."""
    import os

    from reisom_core.hand.model import MANO_DIR_ENV, check_mano_files

    folder = check_mano_files(kind, mano_dir or None)
    if folder is None:
        return ""
    os.environ[MANO_DIR_ENV] = str(folder)
    return str(folder)
