"""The live graph's logic that needs no ROS: the hand stream (side choice, the stream's world frame, the perceived
hand states published at once: ``hand_stream``) and the live stages' outputs on one timeline (``timeline``). The
optimizer node only decodes messages into these and publishes what they return."""

from .hand_stream import HandStreamConfig, LiveHandStream, SideChoice, WorldFrameFix
from .timeline import LiveTimeline, align_live_timeline

__all__ = ["HandStreamConfig", "LiveHandStream", "LiveTimeline", "SideChoice", "WorldFrameFix",
           "align_live_timeline"]
