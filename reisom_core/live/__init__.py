"""The live graph's logic that needs no ROS: the hand stream (side choice, the stream's world frame, the perceived
hand states published at once: ``hand_stream``), the live stages' outputs on one timeline (``timeline``), when
windows close (``windows``), the buffered messages -> a reconstruction (``buffers``) and the process that runs it
(``run_worker``). The optimizer node only decodes messages into these and publishes what they return."""

from .hand_stream import HandStreamConfig, LiveHandStream, SideChoice, WorldFrameFix
from .timeline import LiveTimeline, align_live_timeline
from .windows import WindowSchedule

__all__ = ["HandStreamConfig", "LiveHandStream", "LiveTimeline", "SideChoice", "WorldFrameFix",
           "WindowSchedule", "align_live_timeline"]
