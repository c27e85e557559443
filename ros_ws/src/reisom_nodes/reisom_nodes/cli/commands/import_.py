"""``reisom import SRC --out BAG.mcap``: a video file, image folder, ROS 1/2 bag or DexYCB sequence into a reisom
input bag (camera topics, calibration, prompt, mesh, hand side, and how each was obtained); docs/own-data.md."""

from __future__ import annotations

import argparse
import logging

NAME = "import"
HELP = "turn a recording (video, image folder, ROS 1/2 bag, DexYCB sequence) into a reisom input bag"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from reisom_nodes.cli.source_args import add_source_arguments

    add_source_arguments(parser, "the recording: video file, image folder, ROS 1 .bag, ROS 2 bag (folder, .mcap, "
                                 ".db3) or DexYCB sequence folder")
    parser.add_argument("--out", required=True, help="the bag to write (.mcap, atomically)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    parser.add_argument("--kind", default=None, help="force the source kind (video, folder, rosbag1, rosbag2, dexycb, ho3d)")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from reisom_core.errors import InputError
    from reisom_core.io.importers import import_source

    from reisom_nodes.cli.source_args import import_options, write_dataset_extras

    logging.basicConfig(level=logging.INFO, format="%(message)s")
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise InputError(f"--out {out} exists (use --overwrite to replace it)")
    options, mesh_warnings = import_options(args, out.parent / f"{out.stem}.debug" if args.debug else None)
    from reisom_core.io.importers import detect_kind

    kind = args.kind or detect_kind(args.input)
    report = import_source(args.input, out, options, kind=kind)
    extras = write_dataset_extras(Path(args.input), kind, out, options)
    K = report.intrinsics
    print(f"wrote {out}: {report.frames} frames {report.width}x{report.height} from {report.kind} {report.source} "
          f"({report.size_bytes / 1e6:.1f} MB, {report.seconds:.1f} s)")
    print(f"  intrinsics fx={K.fx:.2f} fy={K.fy:.2f} cx={K.cx:.2f} cy={K.cy:.2f} from {report.intrinsics_origin}; "
          f"depth {report.depth}; stamps from {report.stamps_origin}; side {report.side}")
    if report.prompt:
        print(f"  prompt: {report.prompt}")
    if report.mesh:
        print(f"  mesh: {report.mesh}")
    for note in report.notes:
        print(f"  note: {note}")
    for warning in mesh_warnings + report.warnings:
        print(f"  WARNING: {warning}")
    for name, path in extras.items():
        print(f"  {name}: {path}")
    return 0
