"""Find command modules in a package and attach them as argparse sub-commands."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
from types import ModuleType


def command_modules(package: str) -> list[ModuleType]:
    pkg = importlib.import_module(package)
    modules = []
    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{package}.{info.name}")
        if hasattr(module, "NAME") and hasattr(module, "run"):
            modules.append(module)
    return modules


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults in the option help; a command's EPILOG (e.g. its exit codes) printed as written."""


def attach(subparsers: argparse._SubParsersAction, package: str) -> None:
    for module in command_modules(package):
        parser = subparsers.add_parser(module.NAME, help=module.HELP, description=module.HELP,
                                       epilog=getattr(module, "EPILOG", None), formatter_class=_Formatter)
        if hasattr(module, "add_arguments"):
            module.add_arguments(parser)
        parser.set_defaults(_run=module.run, _parser=parser)
