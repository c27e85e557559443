#!/usr/bin/env python3
"""Set up reisom's environment: Debian packages, ``.venv``, the locked requirements, the ROS interface packages
(``tf2_msgs``, ``reisom_msgs``) built from source into the venv, and the editable ``reisom_core``/``reisom_nodes``.

Python packages come only from the hash locks (requirements/lock.txt, then requirements/lock-nodeps.txt with
``--no-deps``), installed with ``pip install --require-hashes``: exact versions, every file checked against its
recorded sha256. The locks are made from the human-edited requirements/*.in by ``make lock`` (tools/lock.py).

Run by ``make install`` with the bootstrap interpreter (python3.11); standard library only. Idempotent: each step
writes a stamp under ``.venv/.reisom-stamps/`` holding the hash of its inputs and is skipped while it matches, so a
second run takes about a second.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
import lockfile  # noqa: E402

# Needed to build the interface packages (plain cmake + the wheels' rosidl generators).
BUILD_DEBS = ("cmake", "g++", "make")
# Needed at run time: Mesa EGL (moderngl offscreen rendering), libusb + libgomp (open3d), libGL (opencv/open3d).
RUNTIME_DEBS = ("libegl1", "libegl-mesa0", "libgl1-mesa-dri", "libgl1", "libusb-1.0-0", "libgomp1")
# Built with cmake into the venv, in this order (tf2_msgs: /tf's standard type, no Jazzy wheel exists).
INTERFACE_PACKAGES = ("ros_ws/src/tf2_msgs", "ros_ws/src/reisom_msgs")
EDITABLE_PACKAGES = (".", "ros_ws/src/reisom_nodes")


class InstallError(RuntimeError):
    """A step failed; the message says which and what to do."""


def log(msg: str) -> None:
    print(f"[install] {msg}", flush=True)


def sha256_of(parts: list[bytes]) -> str:
    h = hashlib.sha256()
    for part in parts:
        h.update(len(part).to_bytes(8, "little"))
        h.update(part)
    return h.hexdigest()


def files_hash(paths: list[Path], extra: list[str] = ()) -> str:
    parts: list[bytes] = [e.encode() for e in extra]
    for p in sorted(paths):
        parts.append(str(p.relative_to(ROOT)).encode())
        parts.append(p.read_bytes())
    return sha256_of(parts)


class Stamps:
    """One small file per step holding the hash of that step's inputs."""

    def __init__(self, venv: Path) -> None:
        self.dir = venv / ".reisom-stamps"

    def matches(self, step: str, digest: str) -> bool:
        p = self.dir / step
        return p.is_file() and p.read_text().strip() == digest

    def write(self, step: str, digest: str) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        tmp = self.dir / f".{step}.tmp"
        tmp.write_text(digest + "\n")
        os.replace(tmp, self.dir / step)

    def clear(self, step: str) -> None:
        (self.dir / step).unlink(missing_ok=True)


def run(cmd: list[str], *, env: dict[str, str] | None = None, log_file: Path | None = None,
        what: str = "") -> None:
    """Run a command; on failure raise InstallError with the tail of its output."""
    if log_file is None:
        rc = subprocess.call(cmd, env=env, cwd=ROOT)
        if rc != 0:
            raise InstallError(f"{what or cmd[0]} failed (exit {rc}): {' '.join(cmd)}")
        return
    log_file.parent.mkdir(parents=True, exist_ok=True)
    with open(log_file, "ab") as fh:
        fh.write(f"\n$ {' '.join(cmd)}\n".encode())
        fh.flush()
        rc = subprocess.call(cmd, env=env, cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT)
    if rc != 0:
        tail = log_file.read_text(errors="replace").splitlines()[-40:]
        raise InstallError(f"{what or cmd[0]} failed (exit {rc}); last lines of {log_file}:\n  "
                           + "\n  ".join(tail))


# --- Debian packages ------------------------------------------------------------------------------------------

def missing_debs(names: tuple[str, ...]) -> list[str]:
    if shutil.which("dpkg-query") is None:
        return []
    out = subprocess.run(["dpkg-query", "-W", "-f=${Package} ${Status}\n", *names],
                         capture_output=True, text=True).stdout
    installed = {line.split()[0] for line in out.splitlines() if line.endswith(" installed")}
    return [n for n in names if n not in installed]


def ensure_debian_packages(bootstrap_python: str) -> None:
    build, runtime = list(BUILD_DEBS), list(RUNTIME_DEBS)
    if os.path.realpath(bootstrap_python).startswith("/usr/bin/"):
        build += ["python3.11-venv", "python3.11-dev"]  # Debian's interpreter: venv module and Python.h
    if shutil.which("dpkg-query") is None:
        lacking = [t for t in ("cmake", "g++", "make") if shutil.which(t) is None]
        if lacking:
            raise InstallError(f"not a Debian system and {lacking} not found on PATH: install cmake, a C++ "
                               "compiler and make, plus Mesa's EGL libraries, then rerun `make install`")
        log("not a Debian system: make sure Mesa EGL (libEGL), libGL and libusb-1.0 are installed")
        return
    missing = missing_debs(tuple(build) + tuple(runtime))
    if not missing:
        return
    if os.geteuid() == 0:
        log(f"installing Debian packages: {' '.join(missing)}")
        env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
        run(["apt-get", "update"], env=env, what="apt-get update")
        run(["apt-get", "install", "-y", "--no-install-recommends", *missing], env=env, what="apt-get install")
        return
    cmd = f"sudo apt-get update && sudo apt-get install -y {' '.join(missing)}"
    lacking_build = [m for m in missing if m in build]
    if lacking_build:
        raise InstallError(f"missing Debian packages needed to build the ROS interfaces: {' '.join(lacking_build)}"
                           f"\n  run as root: {cmd}")
    log(f"WARNING: missing Debian packages (rendering / open3d will fail without them): {' '.join(missing)}"
        f"\n  run as root: {cmd}")


# --- venv and pip ---------------------------------------------------------------------------------------------

def venv_python(venv: Path) -> Path:
    return venv / "bin" / "python"


def ensure_venv(venv: Path, bootstrap_python: str) -> None:
    py = venv_python(venv)
    if py.exists():
        ver = subprocess.run([str(py), "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                             capture_output=True, text=True, env=_clean_env()).stdout.strip()
        if ver != "3.11":
            raise InstallError(f"{venv} has Python {ver or '(broken)'}, reisom needs 3.11: remove it "
                               f"(rm -rf {venv}) and rerun `make install`")
        return
    log(f"creating {venv} with {bootstrap_python}")
    run([bootstrap_python, "-m", "venv", str(venv)], what="python -m venv")


def _clean_env() -> dict[str, str]:
    """The environment for venv commands: no ROS paths of another install leaking into the build."""
    env = dict(os.environ)
    for key in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH", "COLCON_PREFIX_PATH", "PYTHONPATH",
                "_ROS_WHEELS_BOOTSTRAP_COMPLETE"):
        env.pop(key, None)
    return env


def ensure_requirements(venv: Path, stamps: Stamps, locks: list[Path], nodeps_locks: list[Path]) -> str:
    """Install the hash locks (the ``--no-deps`` ones after the others); the stamp is the locks' own hash."""
    for lock in locks + nodeps_locks:
        if not lock.is_file():
            raise InstallError(f"lock file not found: {lock} (make it with `make lock`)")
    if any(lockfile.recorded_digest(lock) != lockfile.inputs_digest() for lock in locks + nodeps_locks):
        log("WARNING: requirements/*.in changed since the lock was made; installing the lock as it is. "
            "Run `make lock` (then `make install`) to take the change, and commit the new lock.")
    digest = files_hash(locks + nodeps_locks, extra=["py3.11"])
    if stamps.matches("requirements", digest):
        return digest
    py = str(venv_python(venv))
    pip = [py, "-m", "pip", "install", "-q", "--progress-bar", "off", "--require-hashes"]
    for lock in locks:
        log(f"pip install --require-hashes -r {lock.relative_to(ROOT)} (several minutes on a fresh venv)")
        try:
            run(pip + ["-r", str(lock)], env=_clean_env(), what=f"pip install -r {lock.relative_to(ROOT)}")
        except InstallError as exc:
            raise InstallError(f"{exc}\n  If pip found no torch==2.13.0+cpu: that CPU build is not on PyPI; put its wheel "
                               "in a folder and set PIP_FIND_LINKS to it (requirements/README.md). A hash mismatch "
                               "means a file differs from the one locked: do not edit the lock, run `make lock`.") from None
    for lock in nodeps_locks:
        log(f"pip install --require-hashes --no-deps -r {lock.relative_to(ROOT)}")
        run(pip + ["--no-deps", "-r", str(lock)], env=_clean_env(), what=f"pip install --no-deps -r {lock}")
    stamps.write("requirements", digest)
    return digest


# --- fix 3: the wheels' CMake export files name the wheel builder's Python paths ------------------------------

def fix_cmake_exports(venv: Path) -> None:
    run([str(venv_python(venv)), str(ROOT / "tools" / "fix_ros_cmake_exports.py")], env=_clean_env(),
        what="fix_ros_cmake_exports.py")


# --- interface packages ---------------------------------------------------------------------------------------

def _package_files(pkg_dir: Path) -> list[Path]:
    return [p for p in pkg_dir.rglob("*") if p.is_file() and "__pycache__" not in p.parts]


def _site_packages(venv: Path) -> Path:
    return venv / "lib" / "python3.11" / "site-packages"


def ensure_interface_package(venv: Path, stamps: Stamps, pkg_rel: str, req_digest: str, jobs: int) -> None:
    pkg_dir = ROOT / pkg_rel
    name = pkg_dir.name
    digest = files_hash(_package_files(pkg_dir), extra=[req_digest, str(venv.resolve())])
    installed = ((venv / "share" / name / "package.xml").is_file()
                 and (_site_packages(venv) / name / "msg" / "__init__.py").is_file())
    if installed and stamps.matches(f"interfaces-{name}", digest):
        return
    build_dir = venv / "build" / name
    log_file = venv / "build" / f"{name}.log"
    log_file.unlink(missing_ok=True)
    py = str(venv_python(venv))
    t0 = time.monotonic()
    log(f"building {name} with cmake into {venv} (about 15 s; log: {log_file})")
    env = _clean_env()
    configure = ["cmake", "-S", str(pkg_dir), "-B", str(build_dir),
                 f"-DCMAKE_INSTALL_PREFIX={venv.resolve()}", f"-DPython3_EXECUTABLE={py}",
                 f"-DPYTHON_EXECUTABLE={py}", "-DBUILD_TESTING=OFF", "-DCMAKE_BUILD_TYPE=Release"]
    try:
        run(configure, env=env, log_file=log_file, what=f"cmake configure of {name}")
    except InstallError:
        shutil.rmtree(build_dir, ignore_errors=True)  # a stale cache from another venv path: retry once clean
        run(configure, env=env, log_file=log_file, what=f"cmake configure of {name}")
    run(["cmake", "--build", str(build_dir), "--target", "install", "-j", str(jobs)], env=env,
        log_file=log_file, what=f"cmake build of {name}")
    check = f"import {name}.msg"
    run([py, "-c", check], env=env, what=f"import check of {name}")
    stamps.write(f"interfaces-{name}", digest)
    log(f"{name} installed ({time.monotonic() - t0:.0f} s)")


# --- editable reisom packages ---------------------------------------------------------------------------------

def ensure_editable(venv: Path, stamps: Stamps, req_digest: str) -> None:
    inputs: list[Path] = [ROOT / "pyproject.toml"]
    nodes = ROOT / "ros_ws" / "src" / "reisom_nodes"
    for rel in ("setup.py", "setup.cfg", "package.xml"):
        if (nodes / rel).is_file():
            inputs.append(nodes / rel)
    # data_files (launch/, config/, resource/) are copied at install time: a new file needs a reinstall.
    listing = sorted(str(p.relative_to(nodes)) for sub in ("launch", "config", "resource")
                     for p in (nodes / sub).glob("*") if p.is_file())
    digest = files_hash(inputs, extra=[req_digest, *listing])
    site = _site_packages(venv)
    present = all(list(site.glob(f"__editable__*{n}*")) or list(site.glob(f"{n}*.egg-link"))
                  for n in ("reisom_core", "reisom_nodes"))
    if present and stamps.matches("editable", digest):
        return
    log("pip install -e . -e ros_ws/src/reisom_nodes")
    # No build isolation: setuptools is the locked one already in the venv (nothing unhashed is fetched).
    cmd = [str(venv_python(venv)), "-m", "pip", "install", "-q", "--progress-bar", "off", "--no-deps",
           "--no-build-isolation"]
    for rel in EDITABLE_PACKAGES:
        cmd += ["-e", str(ROOT / rel)]
    run(cmd, env=_clean_env(), what="pip install -e")
    stamps.write("editable", digest)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--venv", default=str(ROOT / ".venv"))
    parser.add_argument("--python", default="python3.11", help="the interpreter that creates the venv")
    parser.add_argument("--lock", nargs="+", default=[str(lockfile.LOCK.relative_to(ROOT))],
                        help="hash locks installed with pip install --require-hashes")
    parser.add_argument("--nodeps-lock", nargs="*", default=[str(lockfile.LOCK_NODEPS.relative_to(ROOT))],
                        help="hash locks installed with --require-hashes --no-deps, after the others")
    parser.add_argument("--jobs", type=int, default=max(1, min(4, os.cpu_count() or 1)))
    args = parser.parse_args(argv)

    venv = Path(args.venv)
    if not venv.is_absolute():
        venv = ROOT / venv
    bootstrap = shutil.which(args.python) or args.python
    t0 = time.monotonic()
    try:
        if shutil.which(args.python) is None:
            raise InstallError(f"{args.python} not found: install Python 3.11 (Debian: apt-get install python3.11 "
                               "python3.11-venv python3.11-dev) or run `make PYTHON=/path/to/python3.11`")
        ensure_debian_packages(bootstrap)
        ensure_venv(venv, bootstrap)
        stamps = Stamps(venv)
        locks = [ROOT / r for r in args.lock]
        nodeps_locks = [ROOT / r for r in args.nodeps_lock]
        req_digest = ensure_requirements(venv, stamps, locks, nodeps_locks)
        fix_cmake_exports(venv)
        for pkg in INTERFACE_PACKAGES:
            ensure_interface_package(venv, stamps, pkg, req_digest, args.jobs)
        ensure_editable(venv, stamps, req_digest)
    except InstallError as exc:
        print(f"[install] ERROR: {exc}", file=sys.stderr)
        return 1
    log(f"environment ready in {venv.relative_to(ROOT) if venv.is_relative_to(ROOT) else venv} "
        f"({time.monotonic() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
