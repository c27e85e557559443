"""Disk errors as one message: an OSError while writing an output (ENOSPC, EDQUOT, EROFS, EACCES, EPERM,
ENAMETOOLONG) becomes an ``OutputError`` naming the path and what to do, instead of a traceback."""

from __future__ import annotations

import errno
import os
from pathlib import Path

from reisom_core.errors import OutputError

ADVICE = {
    errno.ENOSPC: "the disk is full: free space there or write the output elsewhere",
    errno.EDQUOT: "the disk quota is exhausted: free space there or write the output elsewhere",
    errno.EROFS: "the file system is read-only: write the output to a writable folder",
    errno.EACCES: "permission denied: write the output to a folder you may write, or fix its permissions",
    errno.EPERM: "operation not permitted: write the output to a folder you may write, or fix its permissions",
    errno.ENAMETOOLONG: "a file name is too long for the file system: choose a shorter output name",
}


def output_error(exc: BaseException, output: str | os.PathLike[str]) -> OutputError | None:
    """The OutputError for a disk error while writing ``output`` (None when ``exc`` is not one)."""
    if not isinstance(exc, OSError) or exc.errno not in ADVICE:
        return None
    path = exc.filename or output
    return OutputError(f"cannot write {Path(path)} ({os.strerror(exc.errno)}): {ADVICE[exc.errno]}; nothing was "
                       f"left under {Path(output)}")


__all__ = ["ADVICE", "output_error"]
