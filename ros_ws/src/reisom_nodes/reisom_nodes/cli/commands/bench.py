"""``reisom bench NAME``: benchmarks with printed figures (never part of the test suite)."""

from __future__ import annotations

import argparse

from reisom_nodes.cli.discovery import attach

NAME = "bench"
HELP = "run a benchmark (its own command, never part of the tests) and print its figures"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench", metavar="BENCH")
    sub.required = True
    attach(sub, "reisom_nodes.cli.bench")


def run(args: argparse.Namespace) -> int:
    return int(args._run(args) or 0)
