"""``reisom export FORMAT RESULT_DIR --out PATH``: robot-learning outputs of a reconstruction."""

from __future__ import annotations

import argparse

NAME = "export"
HELP = ("export a result directory: npz/json trajectory (world frame, + schema), retarget (robot hand joints via "
        "dex-retargeting), lerobot (LeRobot v3.0 dataset), sim (object trajectory + mesh)")
FORMATS = ("npz", "json", "retarget", "lerobot", "sim")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("format", choices=FORMATS, help="output format")
    parser.add_argument("result_dir", help="the --out directory of `reisom reconstruct`")
    parser.add_argument("--out", required=True, help="output file (npz/json/retarget) or folder (lerobot/sim)")
    parser.add_argument("--vertices", action="store_true", help="npz/json: include the hand mesh per frame")
    parser.add_argument("--mesh-format", choices=("ply", "obj"), default="ply", help="npz/json: object mesh file")
    parser.add_argument("--robot", help="retarget/lerobot: allegro, leap, ability, inspire or schunk")
    parser.add_argument("--urdf", help="retarget/lerobot: any robot hand URDF instead of --robot")
    parser.add_argument("--robot-dir", action="append", default=[],
                        help="folder to search for named robots' URDFs (repeatable; also $REISOM_ROBOT_DIR)")
    parser.add_argument("--wrist-link", help="--urdf: link whose world pose is exported (default: URDF root)")
    parser.add_argument("--robot-side", choices=("right", "left"),
                        help="--urdf: the robot hand's side when neither its fingertips' chirality nor its name "
                             "tells (a robot of the other side than the reconstructed hand is refused)")
    parser.add_argument("--tip-links", help="--urdf: fingertip links, comma-separated, thumb first")
    parser.add_argument("--scale", default="1.0",
                        help="retarget: scale of the human hand about the wrist (a number, or 'auto' = robot/human "
                             "hand length)")
    parser.add_argument("--bag", help="lerobot: input bag with the camera frames (default RESULT_DIR/result.mcap)")
    parser.add_argument("--task", default="", help="lerobot: task description")
    parser.add_argument("--camera", default="camera", help="lerobot: name in observation.images.<camera>")
    parser.add_argument("--overwrite", action="store_true", help="lerobot: replace an existing dataset folder")
    parser.add_argument("--invalid-frames", choices=("refuse", "cut", "keep"), default="refuse",
                        help="frames that failed the reconstruction's per-frame quality checks (trajectory.npz "
                             "frame_valid): refuse the export, cut to the longest run of valid frames, or keep them "
                             "with their flags")
    parser.add_argument("--accept-poor", action="store_true",
                        help="export a result that is below its quality gates (summary.json 'quality')")


def run(args: argparse.Namespace) -> int:
    from reisom_core.errors import ConfigError
    from reisom_core.export.export_result import ExportOptions, export_result

    if args.scale == "auto":
        scale = "auto"
    else:
        try:
            scale = float(args.scale)
        except ValueError as exc:
            raise ConfigError(f"--scale must be a number or 'auto', got {args.scale!r}") from exc
    options = ExportOptions(vertices=args.vertices, mesh_format=args.mesh_format, robot=args.robot, urdf=args.urdf,
                            robot_dirs=list(args.robot_dir), wrist_link=args.wrist_link,
                            tip_links=[t.strip() for t in args.tip_links.split(",")] if args.tip_links else None,
                            scale=scale, bag=args.bag, task=args.task, camera=args.camera, overwrite=args.overwrite,
                            invalid_frames=args.invalid_frames, accept_poor=args.accept_poor,
                            robot_side=args.robot_side)
    report = export_result(args.format, args.result_dir, args.out, options)
    for line in report.lines:
        print(line)
    return 0
