"""Every recorded topic count is checked against the run's plan (reisom_nodes.record_plan): the player's
replayed topics, each computed stage's outputs and the optimizer's results. A message lost on the way to the
recorder or one too many (a stale or foreign publisher, a duplicate) fails the run naming the topic, what the
plan expects and what was recorded, instead of a result bag that silently lacks or mixes messages."""

from __future__ import annotations

from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

FAST = ["--set", "interaction.steps=30", "--set", "grasping.steps=30", "--set", "sdf_resolution=32"]
RECORDED = ("/camera/color/image_raw", "/camera/color/camera_info", "/reisom/prompt", "/reisom/object/mask",
            "/reisom/scene/cloud", "/tf", "/tf_static", "/reisom/object/model", "/reisom/object/pose",
            "/reisom/hand/estimates", "/reisom/hand/state", "/reisom/hand/trajectory", "/reisom/grasp",
            "/reisom/viz/markers", "/reisom/end_of_sequence", "/reisom/report")


def _raw_plan(frames: int = 10):
    from reisom_nodes.record_plan import perception_plan
    from reisom_nodes.stages import plan_offline

    counts = {"/camera/color/image_raw": frames, "/camera/depth/image_raw": frames,
              "/camera/color/camera_info": frames, "/reisom/prompt": 1}
    plan = plan_offline(counts)  # a raw RGB-D bag: every stage computed
    return perception_plan(plan, counts, frames, RECORDED), counts


def test_plan_of_a_raw_run_counts_each_publisher():
    from reisom_nodes.record_plan import add_optimizer

    expected, _ = _raw_plan(10)
    add_optimizer(expected, 10, {"/tf": 9, "/reisom/hand/state": 10})
    got = {t: e.to_json() for t, e in expected.topics.items()}
    assert got == {"/camera/color/image_raw": 10, "/camera/color/camera_info": 10, "/reisom/prompt": 1,
                   "/reisom/end_of_sequence": 1, "/reisom/object/mask": 10, "/reisom/scene/cloud": 1,
                   "/tf": 10 + 9,  # scene -> camera per frame (scene stage) + world -> object where tracked
                   "/reisom/object/model": 1, "/reisom/object/pose": 10, "/reisom/hand/estimates": 10,
                   "/reisom/hand/state": 10, "/reisom/viz/markers": 11, "/tf_static": 1, "/reisom/grasp": 1,
                   "/reisom/hand/trajectory": 1, "/reisom/report": 1}
    assert "/camera/depth/image_raw" not in got  # not recorded


def test_shortfall_and_excess_are_named():
    from reisom_nodes.graph import GraphError
    from reisom_nodes.record_plan import add_optimizer

    expected, _ = _raw_plan(10)
    add_optimizer(expected, 10, {"/tf": 10})
    exact = {t: e.low for t, e in expected.topics.items()}
    assert expected.mismatches(exact) == [] and expected.reached(exact)
    expected.check(exact)
    short = dict(exact, **{"/reisom/viz/markers": 9})
    assert not expected.reached(short)
    with pytest.raises(GraphError, match=r"/reisom/viz/markers: expected 11, got 9 \(from optimizer.*lost"):
        expected.check(short)
    extra = dict(exact, **{"/reisom/hand/state": 12, "/stray": 1})
    with pytest.raises(GraphError) as info:
        expected.check(extra)
    msg = str(info.value)
    assert "/reisom/hand/state: expected 10, got 12" in msg and "/stray: expected 0, got 1 (from no publisher" in msg
    assert "stale or foreign publisher" in msg and "lost" not in msg


def test_periodic_scene_cloud_and_accepted_partial_are_ranges():
    from reisom_nodes.record_plan import perception_plan
    from reisom_nodes.stages import plan_offline

    counts = {"/camera/color/image_raw": 10, "/camera/depth/image_raw": 10, "/camera/color/camera_info": 10,
              "/reisom/prompt": 1}
    plan = plan_offline(counts)
    every4 = perception_plan(plan, counts, 10, RECORDED, {"scene": {"cloud_every_frames": 4}})
    assert str(every4.expected("/reisom/scene/cloud")) == "2..3"  # frames 4 and 8, + the end-of-sequence one
    partial = perception_plan(plan, counts, 10, RECORDED, partial=True)
    assert partial.expected("/reisom/object/pose").admits(8) and not partial.expected("/reisom/object/pose").admits(11)


@pytest.fixture(scope="module")
def synth_bag(tmp_path_factory) -> Path:
    synth = pytest.importorskip("reisom_core.synth")
    out = tmp_path_factory.mktemp("synth")
    seq = synth.generate_sequence(synth.SynthConfig(object="box", frames=12, width=96, height=72, task="lift",
                                                    seed=2, hand_model="open"))
    synth.write_synth_dir(out, seq)
    return out / "input.mcap"


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["dropped", "duplicated"])
def test_recording_fault_fails_the_run(synth_bag, tmp_path, capsys, monkeypatch, fault):
    """One hand-mesh marker dropped or duplicated on its way into the recording (as messages were lost when four
    runs shared the machine: 47 of 53 markers, exit 0): exit 2 naming the topic, expected and got, no result.
    (A run without a fault lists every topic's count against the plan in summary.json:
    test_ros_reconstruct.py::test_reconstruct_through_graph_computes_what_the_library_does.)"""
    import reisom_nodes.offline as offline
    from reisom_nodes.cli.main import main
    from reisom_nodes.recorder import RecorderNode

    settle = offline._settle  # the missing message is waited for settle_s (30 s); 3 s are enough here
    monkeypatch.setattr(offline, "_settle", lambda rec, exp, graph, local, s: settle(rec, exp, graph, local, 3.0))

    original = RecorderNode._on_message
    seen = {"n": 0}

    def faulty(self, topic, typename, raw):
        if topic == "/reisom/viz/markers":
            seen["n"] += 1
            if seen["n"] == 3 and fault == "dropped":
                return
            if seen["n"] == 3 and fault == "duplicated":
                original(self, topic, typename, raw)
        original(self, topic, typename, raw)

    monkeypatch.setattr(RecorderNode, "_on_message", faulty)
    out = tmp_path / "out"
    code = main(["reconstruct", str(synth_bag), "--out", str(out), "--in-process", "--accept-poor", *FAST])
    err = capsys.readouterr().err
    got = 12 if fault == "dropped" else 14
    assert code == 2, err[-2000:]
    assert f"/reisom/viz/markers: expected 13, got {got}" in err and "Traceback" not in err, err[-2000:]
    assert not out.exists() and not list(tmp_path.glob(".out.*"))
