"""Entry point of the ``reisom`` console script."""

from __future__ import annotations

import argparse
import sys

from reisom_nodes.cli.discovery import attach


EXIT_CODES = """exit codes (every command):
  0    success (reconstruct: a complete result, or a partial one accepted with --accept-partial)
  2    error: bad input, configuration, missing model or a failed stage (the message names what and where)
  3    poor quality: reconstruct finished, but the result is below the quality gates (summary.json 'quality'
       names each one); --accept-poor accepts it, flagged
  74   an output could not be written (disk full, read-only file system, permissions, name too long)
  130  interrupted (Ctrl-C); 128+N: stopped by signal N (e.g. 143 for SIGTERM)"""
EXIT_OUTPUT = 74


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="reisom",
        description="Reconstruct in-scene hand-object manipulation from RGB-D video (ROS 2 Jazzy + reisom_core).",
        epilog=EXIT_CODES, formatter_class=argparse.RawDescriptionHelpFormatter)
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
        print(f"reisom {args.command}: {'poor quality' if exc.exit_code == 3 else 'error'}: {exc}", file=sys.stderr)
        return int(exc.exit_code)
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
