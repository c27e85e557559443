"""Loading foundation models that are not installed here: lazy upstream imports and weight lookup with clear errors.

Used by every adapter (reisom_core.perception.adapters and the EgoAllo motion prior in reisom_core.optim); nothing here
downloads anything."""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path
from types import ModuleType

from reisom_core.errors import ModelUnavailableError

WEIGHTS_ENV = "REISOM_WEIGHTS_DIR"


def import_upstream(module: str, what: str, install: str, repo_dir: str | None = None) -> ModuleType:
    """Import ``module`` (after putting ``repo_dir`` on sys.path); ModelUnavailableError naming ``install``."""
    if repo_dir:
        p = str(Path(repo_dir).expanduser().resolve())
        if not Path(p).is_dir():
            raise ModelUnavailableError(f"{what}: repo_dir {p} does not exist; {install}")
        if p not in sys.path:
            sys.path.insert(0, p)
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        where = f" (searched {repo_dir} and the Python path)" if repo_dir else ""
        raise ModelUnavailableError(f"{what}: cannot import {module!r}{where}: {exc}. {install}") from exc


def weights_roots(weights_dir: str | None) -> list[Path]:
    roots = [d for d in (weights_dir, os.environ.get(WEIGHTS_ENV)) if d]
    return [Path(d).expanduser() for d in roots]


def find_weights(what: str, explicit: str | None, weights_dir: str | None, subdir: str,
                 names: tuple[str, ...], hint: str) -> Path:
    """A weight file/folder: ``explicit`` if given (must exist), else ``<root>/<subdir>/<name>`` under the
    configured weights_dir or $REISOM_WEIGHTS_DIR. ModelUnavailableError listing where it looked otherwise."""
    if explicit:
        p = Path(explicit).expanduser()
        if p.exists():
            return p
        raise ModelUnavailableError(f"{what}: weights {p} not found. {hint}")
    looked = []
    for root in weights_roots(weights_dir):
        for name in names:
            cand = root / subdir / name
            looked.append(str(cand))
            if cand.exists():
                return cand
    where = ", ".join(looked) if looked else f"(no weights_dir configured and ${WEIGHTS_ENV} unset)"
    raise ModelUnavailableError(f"{what}: weights not found; looked in {where}. {hint}")


def resolve_hf_weights(what: str, ref: str, weights_dir: str | None, subdir: str, hint: str) -> str:
    """A local folder for a Hugging Face model id: an existing path, ``<weights_root>/<subdir>``, or the id itself
    when it is already in the local HF cache (no download is ever started: HF_HUB_OFFLINE is respected)."""
    p = Path(ref).expanduser()
    if p.exists():
        return str(p)
    for root in weights_roots(weights_dir):
        for cand in (root / subdir, root / subdir / ref.split("/")[-1]):
            if cand.is_dir():
                return str(cand)
    try:
        from huggingface_hub import snapshot_download

        return snapshot_download(ref, local_files_only=True)
    except Exception as exc:  # not installed, not cached
        raise ModelUnavailableError(f"{what}: weights {ref!r} are not available locally ({exc}). {hint}") from exc


def torch_device(what: str, device: str):
    import torch

    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ModelUnavailableError(f"{what}: device {device!r} requested but CUDA is not available here; "
                                    "run it on a GPU machine (reisom perceive) or set device: cpu where supported")
    return torch.device(device)
