"""sensor_msgs/PointCloud2 <-> points (N, 3) + colours (N, 3): fields x, y, z float32 and rgb as a packed float
(0x00RRGGBB reinterpreted as float32, the PCL/RViz/Foxglove convention)."""

from __future__ import annotations

from typing import Any

import numpy as np
from jaxtyping import Float

from reisom_core.errors import InputError
from reisom_core.io.convert._buffers import as_bytes
from reisom_core.io.convert.stamps import header
from reisom_core.io.messages import new_msg
from reisom_core.topics import FRAME_SCENE

# sensor_msgs/PointField datatype codes -> numpy
POINTFIELD_DTYPES: dict[int, type] = {1: np.int8, 2: np.uint8, 3: np.int16, 4: np.uint16, 5: np.int32, 6: np.uint32,
                                      7: np.float32, 8: np.float64}
FLOAT32 = 7


def pack_rgb(colors: Float[np.ndarray, "N 3"]) -> np.ndarray:
    """float32 packed RGB of 0..1 colours (quantized to 8 bits per channel)."""
    c = np.clip(np.round(np.asarray(colors, dtype=np.float64) * 255.0), 0, 255).astype(np.uint32)
    return ((c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]).astype(np.uint32).view(np.float32)


def unpack_rgb(packed: np.ndarray) -> Float[np.ndarray, "N 3"]:
    """0..1 float32 colours of packed RGB (float32 or uint32 field)."""
    u = np.ascontiguousarray(packed).view(np.uint32) if packed.dtype.itemsize == 4 else packed.astype(np.uint32)
    rgb = np.stack([(u >> 16) & 0xFF, (u >> 8) & 0xFF, u & 0xFF], axis=1)
    return (rgb.astype(np.float32) / np.float32(255.0)).astype(np.float32)


def points_to_cloud(points: Float[np.ndarray, "N 3"], colors: Float[np.ndarray, "N 3"] | None = None,
                    stamp_ns: int = 0, frame_id: str = FRAME_SCENE) -> Any:
    """An unorganized PointCloud2 (height 1) with x, y, z float32 and, with colours, a packed rgb float."""
    points = np.asarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"points must be (N, 3), got {points.shape}")
    names = ["x", "y", "z"]
    if colors is not None:
        colors = np.asarray(colors)
        if colors.shape != points.shape:
            raise InputError(f"colors {colors.shape} must match points {points.shape}")
        names.append("rgb")
    dtype = np.dtype({"names": names, "formats": ["<f4"] * len(names), "offsets": [4 * i for i in range(len(names))],
                      "itemsize": 4 * len(names)})
    records = np.zeros(points.shape[0], dtype=dtype)
    records["x"], records["y"], records["z"] = points[:, 0], points[:, 1], points[:, 2]
    if colors is not None:
        records["rgb"] = pack_rgb(colors)
    fields = [new_msg("sensor_msgs/msg/PointField", name=n, offset=4 * i, datatype=FLOAT32, count=1)
              for i, n in enumerate(names)]
    n = int(points.shape[0])
    return new_msg("sensor_msgs/msg/PointCloud2", header=header(stamp_ns, frame_id), height=1, width=n,
                   fields=fields, is_bigendian=False, point_step=dtype.itemsize, row_step=dtype.itemsize * n,
                   data=records.view(np.uint8).reshape(-1), is_dense=bool(np.all(np.isfinite(points))))


def cloud_to_points(msg: Any, topic: str = "", drop_invalid: bool = True
                    ) -> tuple[Float[np.ndarray, "N 3"], Float[np.ndarray, "N 3"] | None]:
    """float32 points (N, 3) and 0..1 colours (N, 3) (None without an rgb/rgba field) of a PointCloud2.

    Rows with a non-finite coordinate are dropped when ``drop_invalid``."""
    where = f" on {topic}" if topic else ""
    order = ">" if bool(msg.is_bigendian) else "<"
    names, formats, offsets = [], [], []
    for field in msg.fields:
        if int(field.datatype) not in POINTFIELD_DTYPES:
            raise InputError(f"PointCloud2{where}: field {field.name!r} has unknown datatype {field.datatype}")
        if field.name in ("x", "y", "z", "rgb", "rgba"):
            names.append(str(field.name))
            formats.append(np.dtype(POINTFIELD_DTYPES[int(field.datatype)]).newbyteorder(order))
            offsets.append(int(field.offset))
    if not {"x", "y", "z"} <= set(names):
        raise InputError(f"PointCloud2{where} lacks x, y, z fields (has {[f.name for f in msg.fields]})")
    point_step, width, height, row_step = int(msg.point_step), int(msg.width), int(msg.height), int(msg.row_step)
    try:
        dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})
    except ValueError as exc:
        raise InputError(f"PointCloud2{where}: fields do not fit point_step {point_step}: {exc}") from exc
    data = as_bytes(msg.data)
    if row_step < point_step * width or data.size != row_step * height:
        raise InputError(f"PointCloud2{where}: data has {data.size} bytes, expected row_step {row_step} x height "
                         f"{height} with row_step >= point_step {point_step} x width {width}")
    rows = data.reshape(height, row_step)[:, :point_step * width]
    records = np.ascontiguousarray(rows).reshape(-1).view(dtype)
    points = np.stack([records["x"], records["y"], records["z"]], axis=1).astype(np.float32)
    color_name = "rgb" if "rgb" in names else "rgba" if "rgba" in names else None
    colors = unpack_rgb(np.ascontiguousarray(records[color_name]).astype(records[color_name].dtype.newbyteorder("="))) \
        if color_name else None
    if drop_invalid:
        keep = np.all(np.isfinite(points), axis=1)
        points = points[keep]
        colors = colors[keep] if colors is not None else None
    return points, colors
