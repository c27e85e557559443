"""A left robot hand from a right one (or the reverse): the URDF mirrored in the x-z plane of its root link.

Mirroring by M = diag(1, -1, 1) maps every joint origin ``T = [R | t]`` to ``[M R M | M t]``. A revolute axis
``a`` becomes ``-M a`` (M R(a, q) M = R(-M a, q): the same joint value bends the mirrored finger the mirrored way,
so joint limits stay as they are); a prismatic axis becomes ``M a``. Visual/collision origins are mirrored the
same way and their meshes get a y scale of -1; inertias become ``M I M``. Link and joint names are unchanged, so
the right hand's retargeting config (target links, human keypoints) applies to the mirror as it is; mesh file
names become absolute so the mirrored URDF can live elsewhere. The mirror of a mirror is the original.
"""

from __future__ import annotations

import hashlib
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from reisom_core.errors import InputError

M = np.diag([1.0, -1.0, 1.0])
CACHE_DIR_ENV = "REISOM_ROBOT_CACHE_DIR"
MIRROR_MARK = "reisom:mirrored"


def default_cache_dir() -> Path:
    return Path(os.environ.get(CACHE_DIR_ENV) or Path.home() / ".cache" / "reisom" / "robots")


def _floats(text: str | None, n: int = 3) -> np.ndarray:
    vals = [float(v) for v in (text or "").split()] or [0.0] * n
    if len(vals) != n:
        raise InputError(f"URDF: expected {n} numbers, got {text!r}")
    return np.array(vals)


def _fmt(v: np.ndarray) -> str:
    return " ".join(f"{x:.9g}" for x in (0.0 if abs(x) < 1e-15 else x for x in v))


def _mirror_origin(el: ET.Element | None) -> None:
    if el is None:
        return
    xyz = _floats(el.get("xyz"))
    R = Rotation.from_euler("xyz", _floats(el.get("rpy"))).as_matrix()  # URDF rpy: fixed-axis roll, pitch, yaw
    el.set("xyz", _fmt(M @ xyz))
    el.set("rpy", _fmt(Rotation.from_matrix(M @ R @ M).as_euler("xyz")))


def _mirror_geometry(el: ET.Element, base: Path) -> None:
    _mirror_origin(el.find("origin"))
    mesh = el.find("geometry/mesh")
    if mesh is not None:
        name = mesh.get("filename", "")
        if name and "://" not in name and not Path(name).is_absolute():
            mesh.set("filename", str((base / name).resolve()))
        scale = _floats(mesh.get("scale") or "1 1 1")
        mesh.set("scale", _fmt(scale * np.array([1.0, -1.0, 1.0])))


def mirror_urdf_text(text: str, base_dir: Path, new_name: str | None = None) -> str:
    """The mirrored URDF (see the module docstring) of ``text``; ``base_dir`` resolves relative mesh paths."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise InputError(f"cannot parse URDF: {exc}") from exc
    if root.tag != "robot":
        raise InputError(f"not a URDF (root element <{root.tag}>)")
    for joint in root.findall("joint"):
        _mirror_origin(joint.find("origin"))
        axis = joint.find("axis")
        jtype = joint.get("type")
        if axis is not None or jtype in ("revolute", "continuous", "prismatic"):
            a = _floats(axis.get("xyz") if axis is not None else "1 0 0")
            if axis is None:
                axis = ET.SubElement(joint, "axis")
            axis.set("xyz", _fmt(M @ a if jtype == "prismatic" else -(M @ a)))
    for link in root.findall("link"):
        for el in link.findall("visual") + link.findall("collision"):
            _mirror_geometry(el, base_dir)
        inertial = link.find("inertial")
        if inertial is not None:
            _mirror_origin(inertial.find("origin"))
            inertia = inertial.find("inertia")
            if inertia is not None:
                for key in ("ixy", "iyz"):  # M I M flips the products of inertia that involve y
                    if inertia.get(key) is not None:
                        inertia.set(key, f"{-float(inertia.get(key)):.9g}")
    if new_name:
        root.set("name", new_name)
    return f"<?xml version=\"1.0\"?>\n<!-- {MIRROR_MARK}: mirrored in the x-z plane of the root link by reisom -->\n" \
           + ET.tostring(root, encoding="unicode")


def mirrored_urdf(urdf: str | Path, new_stem: str, cache_dir: str | Path | None = None) -> Path:
    """``cache_dir/<new_stem>-<hash>.urdf``: the mirror of ``urdf`` (written once, atomically; keyed by content)."""
    from reisom_core.io.atomic import atomic_write_text

    urdf = Path(urdf)
    text = urdf.read_text(encoding="utf-8")
    key = hashlib.sha256(text.encode() + str(urdf.resolve().parent).encode()).hexdigest()[:12]
    out = Path(cache_dir or default_cache_dir()) / f"{new_stem}-{key}.urdf"
    if not out.is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out, mirror_urdf_text(text, urdf.resolve().parent, new_name=new_stem))
    return out


def is_mirrored(urdf: str | Path) -> bool:
    try:
        return MIRROR_MARK in Path(urdf).read_text(encoding="utf-8")[:400]
    except OSError:
        return False


__all__ = ["CACHE_DIR_ENV", "default_cache_dir", "is_mirrored", "mirror_urdf_text", "mirrored_urdf"]
