"""Entry point of the ``reisom`` console script."""

from __future__ import annotations

import argparse
import sys

from reisom_nodes.cli.discovery import attach


# Exit codes of every reisom command (documented in README "Exit codes"): 0 success (a complete result, or a
# partial one accepted with --accept-partial), 1 a node or step failed unexpectedly, 2 the input, configuration
# or environment was refused (ReisomError: the message says what and where), 3 the result's quality is poor
# (reisom reconstruct, see --accept-poor), 74 an output could not be written (disk full, read-only, permissions,
# name too long), 130 Ctrl-C, 143 SIGTERM.
EXIT_OUTPUT = 74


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
    from reisom_core.errors import OutputError
    from reisom_core.io.disk_errors import output_error

    try:
        return int(args._run(args) or 0)
    except OutputError as exc:
        print(f"reisom {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_OUTPUT
    except OSError as exc:  # a disk error of a command that did not name its output itself
        err = output_error(exc, exc.filename or "the output")
        if err is None:
            raise
        print(f"reisom {args.command}: error: {err}", file=sys.stderr)
        return EXIT_OUTPUT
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
