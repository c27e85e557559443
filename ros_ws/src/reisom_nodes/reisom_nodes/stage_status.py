"""The typed live status: reisom_msgs/StageStatus on /reisom/status (``reisom_core.topics.STATUS``).

Every live perception node publishes its progress about once a second (frames processed and skipped, the
processed rate, the stamps since the previous status, the share of the time it was busy); the optimizer after
each window and run (frames reconstructed, its coverage of the camera's frames and each stage's, hand states
published, the latency from a frame's arrival to its first hand state). The same figures stay in the RunReports'
``details_json`` on /reisom/report. ``status_line`` renders one message for ``reisom topics hz``.

An environment whose reisom_msgs was built before StageStatus existed cannot publish it: the node then says so
once (rebuild reisom_msgs: ``make install``) and goes on with /reisom/report alone.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from reisom_core import topics as T
from reisom_core.errors import InputError
from reisom_core.io import convert, new_msg

NAN = float("nan")


class StatusPublisher:
    """Publishes StageStatus messages for one node (a no-op, said once, where the type is not built)."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self._pub = None
        try:
            self._pub = node.raw_publisher(T.STATUS)
        except InputError as exc:
            node.get_logger().warning(f"{T.STATUS.name} is off: {exc} (reisom_msgs predates StageStatus: rebuild "
                                      f"it, make install); the same figures stay on {T.RUN_REPORT.name}")

    @property
    def available(self) -> bool:
        return self._pub is not None

    def publish(self, stage: str, stamp_ns: int, *, frames_processed: int = 0, frames_skipped: int = 0,
                processed_hz: float = NAN, busy_fraction: float = NAN, processed_stamps_ns: Iterable[int] = (),
                skipped_stamps_ns: Iterable[int] = (), coverage: dict[str, float] | None = None,
                stage_coverage: dict[str, dict[str, float]] | None = None, hand_states: int = 0,
                latency_s: dict[str, float] | None = None) -> None:
        """One StageStatus; ``coverage`` / ``stage_coverage[stage]``: reisom_core.perception.stage_alignment
        .coverage dicts; ``latency_s``: median, p95, max."""
        if self._pub is None:
            return
        import numpy as np

        cov = coverage or {}
        lat = latency_s or {}
        stages = sorted(stage_coverage or {})
        self._pub.publish_msg(new_msg(
            "reisom_msgs/msg/StageStatus", header=convert.header(max(int(stamp_ns), 0), ""),
            node=self.node.get_name(), stage=stage, frames_processed=int(frames_processed),
            frames_skipped=int(frames_skipped), processed_hz=float(processed_hz), busy_fraction=float(busy_fraction),
            processed_stamps_ns=np.asarray(list(processed_stamps_ns), dtype=np.int64),
            skipped_stamps_ns=np.asarray(list(skipped_stamps_ns), dtype=np.int64),
            coverage_frame_fraction=float(cov.get("frame_fraction", NAN)),
            coverage_duration_fraction=float(cov.get("duration_fraction", NAN)),
            stage_names=stages,
            stage_duration_fraction=np.asarray([stage_coverage[s]["duration_fraction"] for s in stages],
                                               dtype=np.float32),
            hand_states=int(hand_states), latency_median_s=float(lat.get("median", NAN)),
            latency_p95_s=float(lat.get("p95", NAN)), latency_max_s=float(lat.get("max", NAN))))


def _pct(v: float) -> str:
    return "-" if math.isnan(v) else f"{100 * v:.0f} %"


def status_line(msg: Any) -> tuple[str, str]:
    """(node, one line) of a StageStatus message (rosbags-decoded)."""
    line = (f"{msg.stage}: {msg.frames_processed} processed ({msg.processed_hz:.1f}/s), "
            f"{msg.frames_skipped} skipped")
    if not math.isnan(msg.busy_fraction):
        line += f", busy {_pct(msg.busy_fraction)}"
    if not math.isnan(msg.coverage_duration_fraction):
        line += f"; reconstruction covers {_pct(msg.coverage_duration_fraction)} of the duration"
    if len(msg.stage_names):
        line += " (" + ", ".join(f"{n} {_pct(float(v))}" for n, v in zip(msg.stage_names,
                                                                          msg.stage_duration_fraction)) + ")"
    if msg.hand_states:
        line += f"; {msg.hand_states} hand states"
    if not math.isnan(msg.latency_median_s):
        line += f"; latency frame -> hand state median {msg.latency_median_s:.2f} s, p95 {msg.latency_p95_s:.2f} s"
    return msg.node, line
