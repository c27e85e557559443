"""A private, collision-free place on DDS for one offline run (``reisom reconstruct``/``perceive``, benchmarks,
the batch runner): a ROS domain held through a lock file, a per-process DDS partition token, and for in-process
runs a Context that does no discovery at all (per run).

- Domain: ``RunScope.acquire()`` takes a ROS domain whose lock file (``$TMPDIR/reisom-ros-domain-N.lock``) it can
  ``flock`` exclusively, and holds it for the run's lifetime. The lock descriptor is passed to every node process
  of the run (``pass_fds``), so the domain stays taken as long as ANY process of the run lives, even an orphan:
  two runs on one machine never share a domain. An explicit domain that another run holds is refused by name.
- Token: DDS endpoints only match when their partitions match, and every message is delivered through a matched
  endpoint, so the partition is a run token checked by DDS on every message. A run's processes all use a Fast DDS
  profile (reisom's defaults + partition ``reisom-run-<token>``) through ``FASTRTPS_DEFAULT_PROFILES_FILE``:
  publishers of another run (or a stale process of an earlier one), or any ROS tool outside the run, cannot
  enter it. Fast DDS reads that profile once per process, when the first participant is created, so the token is
  per process (one per ``reisom`` CLI call, shared by the runs one Python process makes in turn); when DDS was
  already loaded in this process without it (a test that created a node first), the run keeps that process's
  profile (children get the same one, so the run still talks to itself) and relies on the domain lock alone.
- In-process runs (every node in one rclpy Context: ``reisom reconstruct --in-process``, the optimizer-only
  default) are private per run whatever the profile: their Context is initialized with automatic discovery OFF
  (``graph._init_context``), so its participant matches no endpoint outside itself, neither another process's
  (a ROS tool or a stale node on the same domain) nor a node left over in this process by an earlier run.
  A process-mode run started from a process that already had a DDS participant (not the CLI or the batch
  runner, which start fresh processes) keeps only the domain lock.
"""

from __future__ import annotations

import atexit
import errno
import fcntl
import os
import random
import secrets
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from reisom_core.errors import InputError

PRIVATE_DOMAINS = range(101, 201)  # away from 0 (live graphs) and below the 232 limit of the default port mapping
PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
_PROFILE_ENVS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
_BASE_PROFILE = Path(__file__).with_name("fastdds_profile.xml")

_process_token: str | None = None  # the partition token of this process (None: not decided yet / not possible)
_process_token_decided = False


def lock_dir() -> Path:
    """Where the domain lock files live: the system temp dir (shared by every user's runs on this machine)."""
    return Path(tempfile.gettempdir())


def lock_path(domain: int) -> Path:
    return lock_dir() / f"reisom-ros-domain-{domain}.lock"


def _participant_exists() -> bool:
    """Whether this process already created a DDS participant (Fast DDS then read its profile for good): a
    reisom node was made here, or Fast DDS's shared-memory segments are mapped."""
    import sys

    node_base = sys.modules.get("reisom_nodes.node_base")
    if node_base is not None and getattr(node_base, "nodes_created", 0):
        return True
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return True  # cannot tell: assume it does (the safe side: keep the profile as it is)
    return "/dev/shm/fastrtps_" in maps or "/dev/shm/fastdds_" in maps


def _profile_with_partition(token: str) -> str:
    base = _BASE_PROFILE.read_text()
    partition = f"<qos><partition><names><name>reisom-run-{token}</name></names></partition></qos>"
    for tag in ("data_writer", "data_reader"):
        start = base.index(f"<{tag} ")
        close = base.index(">", start) + 1
        base = base[:close] + "\n    " + partition + base[close:]
    return base


def process_token() -> str | None:
    """This process's DDS partition token: decided on first use, before any participant exists; None when DDS
    was loaded before (its profile cannot change) or the user gave their own Fast DDS profile."""
    global _process_token, _process_token_decided
    if _process_token_decided:
        return _process_token
    _process_token_decided = True
    own = [os.environ.get(v) for v in _PROFILE_ENVS if os.environ.get(v)]
    inherited = [p for p in own if Path(p).name.startswith("reisom-run-") and Path(p).is_file()]
    if inherited:  # a parent's run scope (a run started inside a run's process, or by a test): keep its token
        _process_token = Path(inherited[0]).name.split(".")[0].rsplit("-", 1)[-1]
        return _process_token
    if any(Path(p).resolve() != _BASE_PROFILE.resolve() for p in own) or _participant_exists():
        return None
    token = secrets.token_hex(6)
    path = lock_dir() / f"reisom-run-{os.getpid()}-{token}.fastdds.xml"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(_profile_with_partition(token))
    os.replace(tmp, path)
    atexit.register(lambda: path.unlink(missing_ok=True))
    os.environ.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    os.environ[PROFILE_ENV] = str(path)
    _process_token = token
    return token


def _try_lock(domain: int) -> int | None:
    """An open, exclusively flocked descriptor of the domain's lock file, or None when another run holds it."""
    path = lock_path(domain)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
    except PermissionError:
        return None  # another user's file we cannot open: treat the domain as taken
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            return None
        raise
    try:
        os.fchmod(fd, 0o666)  # other users' runs may lock it later
    except OSError:
        pass
    os.ftruncate(fd, 0)
    os.write(fd, f"pid {os.getpid()} since {time.strftime('%Y-%m-%dT%H:%M:%S')}\n".encode())
    return fd


def _holder(domain: int) -> str:
    try:
        return lock_path(domain).read_text().strip() or "unknown"
    except OSError:
        return "unknown"


@dataclass
class RunScope:
    """A held ROS domain (+ this process's partition token). ``env()`` for the run's processes, ``pass_fds`` to
    keep the lock alive in them, ``release()`` (or a ``with`` block) at the end."""

    domain_id: int
    token: str | None
    _fd: int | None = field(default=None, repr=False)

    @classmethod
    def acquire(cls, domain_id: int | None = None, domains: range = PRIVATE_DOMAINS) -> "RunScope":
        """Hold ``domain_id`` (InputError when another run holds it), or a free domain of ``domains``."""
        token = process_token()
        if domain_id is not None:
            if not 0 <= domain_id <= 232:
                raise InputError(f"ROS domain id must be 0..232, got {domain_id}")
            fd = _try_lock(domain_id)
            if fd is None:
                raise InputError(f"ROS domain {domain_id} is in use by another reisom run ({_holder(domain_id)}; "
                                 f"lock {lock_path(domain_id)}): choose another --domain-id, or leave it out for a "
                                 "free private one")
            return cls(domain_id, token, fd)
        order = list(domains)
        random.Random(os.getpid() ^ time.time_ns()).shuffle(order)
        for domain in order:
            fd = _try_lock(domain)
            if fd is not None:
                return cls(domain, token, fd)
        raise InputError(f"every private ROS domain ({domains.start}..{domains.stop - 1}) is held by another "
                         f"reisom run (lock files {lock_dir()}/reisom-ros-domain-*.lock): wait for one to end")

    @property
    def pass_fds(self) -> tuple[int, ...]:
        return () if self._fd is None else (self._fd,)

    def env(self) -> dict[str, str]:
        """Environment of the run's node processes."""
        out = {"ROS_DOMAIN_ID": str(self.domain_id)}
        if os.environ.get(PROFILE_ENV):
            out[PROFILE_ENV] = os.environ[PROFILE_ENV]
        return out

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # the lock itself ends when the last process of the run has closed it too
            self._fd = None

    def __enter__(self) -> "RunScope":
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def __del__(self) -> None:
        self.release()


def domain_is_held(domain: int) -> bool:
    """Whether some run holds ``domain`` now (for tests and diagnostics)."""
    fd = _try_lock(domain)
    if fd is None:
        return True
    os.close(fd)
    return False


__all__ = ["PRIVATE_DOMAINS", "RunScope", "domain_is_held", "lock_path", "process_token"]
