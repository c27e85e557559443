"""Video files for previews and datasets: RGB frames to an H.264 (yuv420p) mp4 with PyAV, written atomically."""

from __future__ import annotations

from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path

import numpy as np

from reisom_core.errors import InputError
from reisom_core.io.atomic import atomic_write


def even_size(rgb: np.ndarray) -> np.ndarray:
    """Crop one row/column if needed: yuv420p needs even width and height."""
    H, W = rgb.shape[:2]
    return rgb[: H - H % 2, : W - W % 2]


def write_video(path: str | Path, frames: Iterable[np.ndarray], fps: float, codec: str = "libx264",
                crf: int = 23, gop: int | None = None) -> int:
    """Encode uint8 RGB frames (all the same even size) to ``path``; returns the number of frames written."""
    import av

    count = 0

    def write(tmp: Path) -> None:
        nonlocal count
        with av.open(str(tmp), "w", format="mp4") as container:
            stream = None
            for rgb in frames:
                rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
                if rgb.ndim != 3 or rgb.shape[2] != 3:
                    raise InputError(f"video frame {count} must be (H, W, 3) uint8, got {rgb.shape}")
                if stream is None:
                    H, W = rgb.shape[:2]
                    if H % 2 or W % 2:
                        raise InputError(f"video frames need even width and height for yuv420p, got {W}x{H}")
                    stream = container.add_stream(codec, rate=Fraction(fps).limit_denominator(1001))
                    stream.width, stream.height, stream.pix_fmt = W, H, "yuv420p"
                    stream.options = {"crf": str(crf), **({"g": str(gop)} if gop else {})}
                elif rgb.shape[:2] != (stream.height, stream.width):
                    raise InputError(f"video frame {count} is {rgb.shape[1]}x{rgb.shape[0]}, earlier frames "
                                     f"{stream.width}x{stream.height}")
                for packet in stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")):
                    container.mux(packet)
                count += 1
            if stream is None:
                raise InputError(f"no frames to write to {path}")
            for packet in stream.encode():
                container.mux(packet)

    atomic_write(path, write, suffix=".mp4")
    return count


def read_video(path: str | Path) -> np.ndarray:
    """All frames of a video as (T, H, W, 3) uint8 RGB."""
    import av

    path = Path(path)
    if not path.is_file():
        raise InputError(f"video not found: {path}")
    with av.open(str(path)) as container:
        return np.stack([f.to_ndarray(format="rgb24") for f in container.decode(video=0)])
