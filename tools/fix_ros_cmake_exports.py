#!/usr/bin/env python3
"""Rewrite the wheel builder's Python paths in the ROS wheels' CMake export files to this interpreter's paths.

The ROS 2 Jazzy wheels' ``share/*/cmake/*.cmake`` files name ``/opt/python/cpXY-cpXY/include/python3.X`` and
``.../site-packages/numpy/_core/include`` of the machine that built them; CMake then refuses the imported
``*__rosidl_generator_py`` targets when an interface package is built against them. Run with the venv's Python
(needs numpy); idempotent, and to be rerun after the ROS wheels are reinstalled.
"""

from __future__ import annotations

import os
import re
import sys
import sysconfig
from pathlib import Path

_NUMPY = re.compile(r"/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/(?:_core|core)/include")
_PYINC = re.compile(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+")


def fix(prefix: Path) -> tuple[int, list[Path]]:
    """Rewrite every export file under ``prefix/share``; returns (files changed, files still naming /opt/python)."""
    import numpy

    py_include = sysconfig.get_path("include")
    np_include = numpy.get_include()
    changed = 0
    leftovers: list[Path] = []
    for path in sorted(prefix.glob("share/*/cmake/*.cmake")):
        text = path.read_text()
        if "/opt/python/" not in text:
            continue
        new = _NUMPY.sub(lambda _m: np_include, text)
        new = _PYINC.sub(lambda _m: py_include, new)
        if new != text:
            tmp = path.with_name(f".{path.name}.tmp")
            tmp.write_text(new)
            os.replace(tmp, path)
            changed += 1
        if "/opt/python/" in new:
            leftovers.append(path)
    return changed, leftovers


def main() -> int:
    prefix = Path(sys.prefix)
    changed, leftovers = fix(prefix)
    if changed:
        print(f"[install] rewrote the wheel-builder Python paths in {changed} CMake export file(s) under "
              f"{prefix}/share", flush=True)
    for path in leftovers:
        print(f"[install] WARNING: {path} still names /opt/python/ (an unknown pattern)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
