"""When the live optimizer's sliding windows close, and from when a refined state's latency counts.

A window covers ``window_s`` of stream. It closes when the optimizer receives the hand stage's estimate of a frame
at or past its end (the hand stage lags the camera by its processing time: only then are the window's hand-stage
frames all in), and that moment is when "the latency after a window closes" starts for each frame of it (the
issue's figure: a frame's refined state published - its window's close). The next window ends ``window_s`` after
that frame. A window that closes while a run is in progress is pending: the next run starts as soon as the
running one ends and takes every frame no run published yet, so its frames' latency includes that wait.

``window_span`` says which frames a window run takes: every frame no run published yet (at most ``window_max_s``
of the newest), but only as far as the object pose stage reached (its newest pose + ``hold_s``: a frame past it
has no object pose, and a window whose frames all lack one fails), only with a pose in reach of them, and only
once the hand stage saw a hand in them (a window without one fails as well); otherwise the run waits (None) and
costs nothing.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass, field


@dataclass
class WindowSchedule:
    """The live windows' ends and close times (stamps in ns, times in monotonic seconds)."""

    window_s: float
    closes: list[tuple[int, float]] = field(default_factory=list)  # (end stamp, when it closed), by stamp
    next_end_ns: int | None = None  # the end of the window being filled
    closed_end_ns: int = -1  # the newest closed window's end
    run_end_ns: int = -1  # the end of the newest window a run started on

    def on_hand_frame(self, stamp_ns: int, now: float) -> int | None:
        """A hand-stage frame arrived at ``now``: the end of the window it closed (its stamp), or None."""
        if self.next_end_ns is None:  # the stream's first hand-stage frame opens the first window
            self.next_end_ns = stamp_ns + int(self.window_s * 1e9)
            return None
        if stamp_ns < self.next_end_ns:
            return None
        self.closes.append((stamp_ns, now))
        self.closed_end_ns = stamp_ns
        self.next_end_ns = stamp_ns + int(self.window_s * 1e9)
        return stamp_ns

    @property
    def pending(self) -> bool:
        """A window closed that no run started on yet."""
        return self.closed_end_ns > self.run_end_ns

    def started(self, window_end_ns: int) -> None:
        """A window run started on the frames up to ``window_end_ns``."""
        self.run_end_ns = max(self.run_end_ns, int(window_end_ns))

    def close_of(self, stamp_ns: int, default: float) -> float:
        """When the window of the frame at ``stamp_ns`` closed: the first window whose end is at or after it;
        ``default`` where none has (a window closed by the wall clock, e.g. after the stream stopped)."""
        i = bisect.bisect_left(self.closes, (int(stamp_ns), -float("inf")))
        return self.closes[i][1] if i < len(self.closes) else default


def window_span(window_end_ns: int, published_ns: int, window_s: float, window_max_s: float,
                pose_ns: Sequence[int], hold_s: float, hand_seen_ns: Sequence[int] | None = None
                ) -> tuple[int, int] | None:
    """The new frames ``(first, last)`` (stamps, ns, inclusive) of a window run on the window that ends at
    ``window_end_ns``, or None when it cannot run yet (see the module docstring). ``published_ns``: the newest
    frame a run published; ``pose_ns``: sorted stamps of the object pose stage's frames with a pose (not lost);
    ``hand_seen_ns``: sorted stamps of the hand-stage frames with a hand (None: not known, no check)."""
    span = window_span_or_wait(window_end_ns, published_ns, window_s, window_max_s, pose_ns, hold_s, hand_seen_ns)
    return span if isinstance(span, tuple) else None


def window_span_or_wait(window_end_ns: int, published_ns: int, window_s: float, window_max_s: float,
                        pose_ns: Sequence[int], hold_s: float, hand_seen_ns: Sequence[int] | None = None
                        ) -> tuple[int, int] | str:
    """``window_span``, or instead of None what the run waits for: ``object_pose`` (no pose in reach of the new
    frames yet) or ``hand`` (no hand seen in them yet; ``reisom_core.live.latency``)."""
    first = max(min(window_end_ns - int(window_s * 1e9), published_ns + 1),
                window_end_ns - int(max(window_max_s, window_s) * 1e9))
    if not len(pose_ns):
        return "object_pose"
    hold = int(hold_s * 1e9)
    last = min(int(window_end_ns), int(pose_ns[-1]) + hold)
    if last < first:
        return "object_pose"
    i = bisect.bisect_left(pose_ns, first - hold)  # a pose in reach of the new frames
    if i >= len(pose_ns) or pose_ns[i] > last + hold:
        return "object_pose"
    if hand_seen_ns is not None:
        i = bisect.bisect_left(hand_seen_ns, first)
        if i >= len(hand_seen_ns) or hand_seen_ns[i] > last:
            return "hand"
    return first, last


__all__ = ["WindowSchedule", "window_span", "window_span_or_wait"]
