"""One implementation, two array types: geometry functions are written once in torch and accept numpy too.

``@numpy_compatible`` converts numpy (and Python scalar/list) array arguments to float64 torch tensors, runs the
torch implementation, and converts tensor results back to numpy in the input's float dtype. Torch inputs pass
through untouched, so autograd works on the torch path; numpy arrays mixed with tensors are converted to the
tensors' dtype and device and the result stays torch.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
import torch

F = TypeVar("F", bound=Callable[..., Any])


def _to_numpy(x: Any, dtype: np.dtype) -> Any:
    if isinstance(x, torch.Tensor):
        a = x.detach().cpu().numpy()
        return a.astype(dtype, copy=False) if a.dtype.kind == "f" else a
    if isinstance(x, tuple):
        return tuple(_to_numpy(v, dtype) for v in x)
    if isinstance(x, list):
        return [_to_numpy(v, dtype) for v in x]
    if isinstance(x, dict):
        return {k: _to_numpy(v, dtype) for k, v in x.items()}
    return x


def numpy_compatible(fn: F) -> F:
    """Let a torch geometry function take numpy arrays (positional or keyword) and give numpy back."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        values = list(args) + list(kwargs.values())
        tensors = [v for v in values if isinstance(v, torch.Tensor)]
        if tensors:
            if not any(isinstance(v, np.ndarray) for v in values):
                return fn(*args, **kwargs)
            # Mixed inputs: numpy arrays join the torch computation (dtype/device of the first float tensor).
            ref = next((t for t in tensors if t.is_floating_point()), tensors[0])
            dt = ref.dtype if ref.is_floating_point() else torch.float64

            def conv_t(v: Any) -> Any:
                if isinstance(v, np.ndarray) and v.dtype.kind in "fiu":
                    return torch.as_tensor(np.ascontiguousarray(v), device=ref.device).to(dt)
                return v

            return fn(*[conv_t(a) for a in args], **{k: conv_t(v) for k, v in kwargs.items()})
        out_dtype = np.dtype(np.float64)
        for v in values:
            if isinstance(v, np.ndarray) and v.dtype.kind == "f":
                out_dtype = v.dtype
                break

        def conv(v: Any) -> Any:
            if isinstance(v, np.ndarray):
                if v.dtype.kind in "fiu" and v.dtype != np.bool_:
                    return torch.from_numpy(np.ascontiguousarray(v, dtype=np.float64))
                return torch.from_numpy(np.ascontiguousarray(v))
            if isinstance(v, (list, tuple)) and v and all(isinstance(e, (int, float)) for e in v):
                return torch.tensor(v, dtype=torch.float64)
            return v

        result = fn(*[conv(a) for a in args], **{k: conv(v) for k, v in kwargs.items()})
        return _to_numpy(result, out_dtype)

    return wrapper  # type: ignore[return-value]
