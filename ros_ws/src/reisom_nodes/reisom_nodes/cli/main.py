"""Entry point of the ``reisom`` console script."""

from __future__ import annotations

import argparse
import sys

from reisom_nodes.cli.discovery import attach


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="reisom",
        description="Reconstruct in-scene hand-object manipulation from RGB-D video (ROS 2 Jazzy + reisom_core).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    attach(sub, "reisom_nodes.cli.commands")
    return parser


def main(argv: list[str] | None = None) -> int:
    from reisom_core.errors import ReisomError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except ReisomError as exc:
        print(f"reisom {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"reisom {args.command}: interrupted", file=sys.stderr)
        return 130
    except BaseException as exc:
        from reisom_nodes.graph import Terminated

        if not isinstance(exc, Terminated):
            raise
        print(f"reisom {args.command}: {exc}; stopped (no partial output kept)", file=sys.stderr)
        return 128 + int(exc.signum)


if __name__ == "__main__":
    sys.exit(main())
