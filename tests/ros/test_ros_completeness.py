"""Completeness is checked, not assumed: the player announces the frames, and when a stage's output for a frame
never arrives the optimizer fails naming the topic and the frame (or, when asked, reconstructs the rest and
says so), instead of reconstructing what it has as if it were everything."""

from __future__ import annotations

from pathlib import Path

import pytest

from ros_helpers import wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow]

FAST = ["interaction.steps=20", "grasping.steps=20", "sdf_resolution=32"]
PLAYED = ["/camera/color/camera_info", "/tf", "/reisom/object/pose", "/reisom/hand/estimates",
          "/reisom/object/model", "/reisom/scene/cloud"]


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> tuple[Path, Path]:
    synth = pytest.importorskip("reisom_core.synth")
    from reisom_core.io import BagReader, BagWriter

    out = tmp_path_factory.mktemp("synth")
    seq = synth.generate_sequence(synth.SynthConfig(object="box", frames=12, width=96, height=72, task="lift",
                                                    seed=2, hand_model="open"))
    synth.write_synth_dir(out, seq)
    gap = out / "pose_gap.mcap"
    n = 0
    with BagReader(out / "input.mcap") as reader, BagWriter(gap) as writer:
        for raw in reader.raw_messages():
            if raw.topic == "/reisom/object/pose":
                n += 1
                if n == 6:  # frame 5: the object pose stage "dropped" it
                    continue
            writer.add(raw.topic, raw.msgtype, raw.data, raw.stamp_ns)
    return out / "input.mcap", gap


def _run(full: Path, gap: Path, accept_partial: bool):
    from reisom_nodes.graph import Graph, GraphError, NodeSpec
    from reisom_nodes.run_scope import RunScope

    off = {"offline": True}
    specs = [NodeSpec("optimizer", parameters={**off, "exit_after_run": True, "eos_idle_timeout_s": 1.0,
                                               "overrides": FAST, "publish_markers": False,
                                               "accept_partial": accept_partial, "hand_model": "open"}),
             NodeSpec("recorder", parameters={**off, "output": str(gap.with_suffix(".rec.mcap")), "stream": False,
                                              "topics": ["/reisom/report"]})]
    announcer = NodeSpec("player", "announcer", parameters={
        **off, "bag": str(full), "rate": 0.0, "topics": ["/camera/color/camera_info"], "announce_sequence": True,
        "end_of_sequence": False, "wait_for_subscribers": ["/camera/color/camera_info=1"]})
    player = NodeSpec("player", parameters={**off, "bag": str(gap), "rate": 0.0, "topics": PLAYED,
                                            "wait_for_subscribers": [f"{t}=1" for t in PLAYED]})
    with RunScope.acquire() as scope:
        graph = Graph(specs, "in_process", scope=scope)
        try:
            graph.start()
            graph.start([announcer])
            # the announcement goes out before the frames (as one player does it): the announcer is done once the
            # optimizer acknowledged all it sent
            wait_for(lambda: graph.done("announcer"), 60, "the sequence announcement")
            graph.start([player])
            error: list[str] = []

            def ended() -> bool:
                try:
                    return graph.done("reisom_optimizer")
                except GraphError as exc:
                    error.append(str(exc))
                    return True

            wait_for(ended, 180, "the optimizer to end")
            recorder = graph.nodes["reisom_recorder"]
            if not error:  # the report goes out as the optimizer ends: receive it before the graph stops
                wait_for(lambda: recorder.counts().get("/reisom/report", 0) >= 1, 120, "the run report")
            return error, graph.nodes["reisom_optimizer"], recorder
        finally:
            graph.stop()


def test_a_frame_that_never_arrives_fails_naming_topic_and_frame(bags):
    error, optimizer, _ = _run(*bags, accept_partial=False)
    assert error, "the optimizer reconstructed an incomplete sequence"
    assert "incomplete input" in error[0] and "/reisom/object/pose lacks 1 of 12 frames: 5 (" in error[0], error
    assert "--accept-partial" in error[0]
    assert optimizer.last_result is None


def test_an_accepted_partial_run_is_flagged(bags):
    import json

    from reisom_core.io.cdr import deserialize

    error, optimizer, recorder = _run(*bags, accept_partial=True)
    assert not error, error
    assert optimizer.last_result is not None and optimizer.last_result.num_frames == 11
    wait_for(lambda: recorder.counts().get("/reisom/report", 0) >= 1, 120, "the run report")
    with recorder.recording.lock:
        raw = [m[4] for m in recorder.recording.messages if m[0] == "/reisom/report"][-1]
    details = json.loads(deserialize(raw, "reisom_msgs/msg/RunReport").details_json)
    assert details["completeness"] == {"frames_announced": 12, "missing": {"/reisom/object/pose": [5]},
                                       "description": details["completeness"]["description"],
                                       "accepted_partial": True}
    assert any("partial reconstruction (accepted)" in w for w in details["warnings"])
