"""A recorder stopped by Ctrl-C keeps every message its publisher saw delivered.

A reliable publisher counts a message as delivered once the recorder's middleware holds it, which can be before
the recorder's callback took it (a busy machine, a slow first message). The player exits once everything is
acknowledged; a Ctrl-C to the recorder right then used to raise inside the callback and leave the rest of the
queue out of the file. Here the recorder's first callback is held until the stop signal has arrived, so the
whole bag is still queued when the recorder is told to stop."""

from __future__ import annotations

import pytest

from ros_helpers import child, stop, wait_for

pytestmark = pytest.mark.ros

MESSAGES = 8

# The recorder's console entry point, with its first callback held until the node was told to stop (at most 60 s).
HELD_RECORDER = """
import sys, time
from reisom_nodes import recorder

original = recorder.RecorderNode._on_message

def held_first(self, topic, typename, raw):
    if not getattr(self, "_held", False):
        self._held = True
        deadline = time.monotonic() + 60.0
        while not self.done.is_set() and time.monotonic() < deadline:
            time.sleep(0.01)
    original(self, topic, typename, raw)

recorder.RecorderNode._on_message = held_first
recorder.main(sys.argv[1:])
"""


def test_ctrl_c_keeps_what_was_delivered(tmp_path, ros_domain_id):
    from rosbags.highlevel import AnyReader

    from reisom_core.io import BagWriter, new_msg

    src, out = tmp_path / "in.mcap", tmp_path / "recorded.mcap"
    with BagWriter(src) as bag:
        for i in range(MESSAGES):
            bag.add("/chatter", "std_msgs/msg/String", new_msg("std_msgs/msg/String", data=f"hello {i}"),
                    1_000_000_000 + i * 10_000_000)
    with child(["-c", HELD_RECORDER, "--ros-args", "-p", f"output:={out}", "-p",
                "topics:=['/chatter:std_msgs/msg/String']", "-p", "offline:=true"]) as recorder:
        with child(["-m", "reisom_nodes.player", "--ros-args", "-p", f"bag:={src}", "-p", "rate:=0.0",
                    "-p", "offline:=true", "-p", "end_of_sequence:=false",
                    "-p", "wait_for_subscribers:=['/chatter=1']"]) as player:
            wait_for(lambda: player.poll() is not None, 60, "the player to finish")
            assert player.returncode == 0, player.stdout.read().decode(errors="replace")
        # every message is acknowledged, the recorder's first callback still held: stop it now
        code = stop(recorder, timeout_s=30.0)
        log = recorder.stdout.read().decode(errors="replace")
    assert code == 130, log  # Ctrl-C's exit code, after a clean finish
    assert "Traceback" not in log and "SIGINT: finished" in log, log
    with AnyReader([out]) as reader:
        got = [reader.deserialize(raw, conn.msgtype).data for conn, _, raw in reader.messages()]
    assert got == [f"hello {i}" for i in range(MESSAGES)], log
