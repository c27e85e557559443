"""Benchmark figures: per-frame error curves (e.g. MRPE and penetration over time, input vs reisom) with
matplotlib's Agg backend, written atomically as PNG."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from reisom_core.errors import InputError
from reisom_core.io.atomic import atomic_write

DEFAULT_UNITS = {"mrpe_mm": "mm", "mpjpe_mm": "mm", "penetration_mm": "mm", "id_mm": "mm", "iv_cm3": "cm³",
                 "jm": "mm/s³"}


def plot_per_frame_errors(per_frame: Mapping[str, Mapping[str, np.ndarray]], out_path: str | Path,
                          stamps_s: np.ndarray | None = None, title: str | None = None,
                          units: Mapping[str, str] | None = None, grasp_frame: int | None = None) -> Path:
    """One subplot per metric, one line per method: ``per_frame[method][metric]`` is a (T,) array (NaN = no
    value, e.g. a frame where the hand is not visible). The x axis is time (s) if ``stamps_s`` is given, else
    frame index; ``grasp_frame`` draws a dashed line at t*."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not per_frame:
        raise InputError("plot_per_frame_errors: no methods given")
    metrics: list[str] = []
    for series in per_frame.values():
        metrics += [m for m in series if m not in metrics]
    units = {**DEFAULT_UNITS, **(units or {})}
    fig, axes = plt.subplots(len(metrics), 1, figsize=(8, 2.6 * len(metrics)), sharex=True, squeeze=False)
    colors = {m: f"C{i}" for i, m in enumerate(per_frame)}  # one colour per method across subplots
    for ax, metric in zip(axes[:, 0], metrics):
        for method, series in per_frame.items():
            if metric not in series:
                continue
            y = np.asarray(series[metric], dtype=np.float64)
            if stamps_s is not None and len(stamps_s) != len(y):
                raise InputError(f"{method}/{metric}: {len(y)} values for {len(stamps_s)} stamps")
            x = np.arange(len(y)) if stamps_s is None else np.asarray(stamps_s) - stamps_s[0]
            mean = np.nanmean(y) if np.any(np.isfinite(y)) else float("nan")
            ax.plot(x, y, label=f"{method} (mean {mean:.2f})", lw=1.4, color=colors[method])
        if grasp_frame is not None:
            gx = grasp_frame if stamps_s is None else stamps_s[grasp_frame] - stamps_s[0]
            ax.axvline(gx, color="gray", ls="--", lw=1, label="grasp t*")
        ax.set_ylabel(f"{metric} [{units.get(metric, '')}]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[-1, 0].set_xlabel("time [s]" if stamps_s is not None else "frame")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out_path = Path(out_path)
    atomic_write(out_path, lambda p: fig.savefig(p, dpi=110, format="png"), suffix=".png")
    plt.close(fig)
    return out_path
