"""The error hierarchy: every failure reisom reports to a user is a ``ReisomError`` naming what and where."""

from __future__ import annotations


class ReisomError(Exception):
    """Base class of every error reisom raises on purpose (bad input, missing model, lost track...).

    ``exit_code``: the CLI's exit status for it (README "Exit codes": 0 ok, 2 error, 3 poor quality, 130
    interrupted)."""

    exit_code = 2


class ConfigError(ReisomError):
    """A configuration file or value is invalid."""


class InputError(ReisomError):
    """Input data (a bag, a topic, an array) is missing, malformed or inconsistent."""


class ModelUnavailableError(ReisomError):
    """A foundation model's code or weights are not installed here; the message says what to install where."""


class PoorQualityError(ReisomError):
    """The run finished but its result is below the quality gates (reisom_core.quality); the message names each
    failed gate and the way out (``--accept-poor``)."""

    exit_code = 3


class OutputError(ReisomError):
    """An output cannot be written (disk full, read-only file system, permissions, name too long); the message
    names the path and what to do. ``reisom`` exits 74 (EX_IOERR) on it."""

    exit_code = 74
