"""The requirements lock: which files are its inputs, the digest that ties a lock to them, and a small parser.

Standard library only (``tools/install.py`` runs it with the bootstrap interpreter before the venv exists).

Layout (see requirements/README.md):
  requirements/*.in            human-edited inputs (one requirement a line, comments allowed)
  requirements/*-nodeps.in     inputs installed with ``pip install --no-deps`` (exact ``==`` pins only)
  requirements/optional-*.in   not locked, not installed
  requirements/lock.txt        every package of the normal inputs, transitive ones included, ``==`` + hashes
                               (pip-compile's output)
  requirements/lock-nodeps.txt every package of the --no-deps inputs, ``==`` + the hash of the file pip picks
Each lock starts with a line ``# inputs-sha256: <digest>``: the digest of all inputs when it was made. A lock whose
digest differs from the inputs' present digest is stale (``make lock`` regenerates it).
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REQ_DIR = ROOT / "requirements"
LOCK = REQ_DIR / "lock.txt"
LOCK_NODEPS = REQ_DIR / "lock-nodeps.txt"
DIGEST_PREFIX = "# inputs-sha256: "
# What the lock is resolved for (pip-compile resolves markers for the interpreter and platform it runs on).
LOCK_PLATFORM = "CPython 3.11, Linux x86_64 (glibc >= 2.28)"


def normal_inputs(req_dir: Path = REQ_DIR) -> list[Path]:
    """The inputs resolved together into lock.txt, in a fixed order: core, ros, dev, then the others by name."""
    first = [req_dir / f"{n}.in" for n in ("core", "ros", "dev")]
    rest = sorted(p for p in req_dir.glob("*.in")
                  if p not in first and not p.name.endswith("-nodeps.in") and not p.name.startswith("optional-"))
    return [p for p in first if p.is_file()] + rest


def nodeps_inputs(req_dir: Path = REQ_DIR) -> list[Path]:
    return sorted(req_dir.glob("*-nodeps.in"))


def inputs_digest(req_dir: Path = REQ_DIR) -> str:
    """sha256 over the names and bytes of every locked input file (normal and --no-deps)."""
    h = hashlib.sha256()
    for p in sorted(normal_inputs(req_dir) + nodeps_inputs(req_dir), key=lambda q: q.name):
        for part in (p.name.encode(), p.read_bytes()):
            h.update(len(part).to_bytes(8, "little"))
            h.update(part)
    return h.hexdigest()


def recorded_digest(lock: Path) -> str | None:
    """The ``# inputs-sha256:`` digest written into a lock, None when it has none."""
    if not lock.is_file():
        return None
    for line in lock.read_text().splitlines():
        if line.startswith(DIGEST_PREFIX):
            return line[len(DIGEST_PREFIX):].strip()
    return None


def canonical_name(name: str) -> str:
    """PEP 503 normalised project name."""
    return re.sub(r"[-_.]+", "-", name).lower()


@dataclass
class Pin:
    name: str          # canonical
    version: str
    hashes: list[str] = field(default_factory=list)  # "sha256:<hex>"
    marker: str = ""   # environment marker after ';' (pip-compile writes none for this single-platform lock)


def parse_lock(lock: Path) -> dict[str, Pin]:
    """The ``name==version`` entries of a hash lock (continuation lines joined) keyed by canonical name."""
    pins: dict[str, Pin] = {}
    logical: list[str] = []
    buf = ""
    for raw in lock.read_text().splitlines():
        line = raw.split(" #", 1)[0].rstrip() if not raw.lstrip().startswith("#") else ""
        if not line.strip():
            if buf:
                logical.append(buf)
                buf = ""
            continue
        if line.endswith("\\"):
            buf += line[:-1] + " "
            continue
        logical.append(buf + line)
        buf = ""
    if buf:
        logical.append(buf)
    for entry in logical:
        entry = entry.strip()
        if not entry or entry.startswith("-"):
            continue
        head = re.split(r"\s--hash", entry, maxsplit=1)[0]
        req, _, marker = head.partition(";")
        m = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)(\[[^\]]*\])?\s*==\s*(\S+)$", req.strip())
        if m is None:
            raise ValueError(f"{lock.name}: not an exact pin: {entry!r}")
        name = canonical_name(m.group(1))
        hashes = re.findall(r"--hash[= ]([a-z0-9]+:[0-9a-f]+)", entry)
        pins[name] = Pin(name, m.group(3), hashes, marker.strip())
    return pins


def input_lines(path: Path) -> list[str]:
    """The requirement lines of an input file (comments, blank lines and pip options left out)."""
    out = []
    for raw in path.read_text().splitlines():
        line = raw.split("#", 1)[0].strip()
        if line and not line.startswith("-"):
            out.append(line)
    return out
