"""A live run at the camera's rate: a short synthetic sequence's perception topics played at rate 1.0 into the
optimizer in live mode, the pose and scene stages having skipped two frames in three and the hand stage one in
two (as live stages that cannot keep up do). The optimizer reconstructs every camera frame (interpolating the
poses the stages skipped, completing the hand where the hand stage skipped), publishes hand states from its
sliding windows (and the perceived hand at once, once a window fixed the world frame) while the stream runs,
carries the grasp from window to window, reconstructs the whole stream at its end and reports coverage and
latency. Windows and the final run are reconstructed in the optimizer's run worker (another process)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from ros_helpers import wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow]

FAST = ["interaction.steps=30", "grasping.steps=30", "sdf_resolution=32"]
SKIPPED = {"/reisom/object/pose": 3, "/tf": 3, "/reisom/hand/estimates": 2}  # keep one frame in N
RAW = ("/camera/color/image_raw", "/camera/depth/image_raw", "/reisom/object/mask", "/reisom/prompt")


def _thinned_bag(tmp_path):
    from reisom_core import synth
    from reisom_core.io import BagReader, BagWriter

    seq = synth.generate_sequence(synth.SynthConfig(object="box", frames=24, width=96, height=72, task="lift",
                                                    seed=2, hand_model="open"))
    src, _ = synth.write_synth_dir(tmp_path / "synth", seq)
    dst = tmp_path / "thinned.mcap"
    counts: dict[str, int] = {}
    with BagReader(src) as reader, BagWriter(dst) as writer:
        for raw in reader.raw_messages():
            i = counts.get(raw.topic, 0)
            counts[raw.topic] = i + 1
            if raw.topic in RAW or i % SKIPPED.get(raw.topic, 1):
                continue
            writer.add(raw.topic, raw.msgtype, raw.data, raw.stamp_ns)
    return dst, seq.gt.num_frames


def _live_run(tmp_path, ros_domain_id, **parameters):
    """The thinned bag at rate 1.0 into a live optimizer (window_s 0.3): (its final report, the hand states
    that came, in order: (stamp, frame_id, hand_pose), frames, hand-stage frames, timeline frames)."""
    from reisom_core import topics as T
    from reisom_core.io.cdr import deserialize

    from reisom_nodes.cli.bench.live import _Probe
    from reisom_nodes.graph import Graph, NodeSpec

    bag, frames = _thinned_bag(tmp_path)
    hand_frames = len(range(0, frames, SKIPPED["/reisom/hand/estimates"]))
    timeline = max(range(0, frames, SKIPPED["/reisom/hand/estimates"])) + 1  # camera frames, first..last hand frame
    probe = _Probe(ros_domain_id)
    states: list[tuple[int, str, np.ndarray]] = []

    def on_state(raw: bytes) -> None:
        msg = deserialize(bytes(raw), T.HAND_STATE.msgtype)
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        with probe.lock:
            states.append((stamp, str(msg.header.frame_id), np.array(msg.hand_pose, np.float64)))

    probe.node.raw_subscription(T.HAND_STATE, on_state)
    graph = Graph([NodeSpec("optimizer", parameters={"window_s": 0.3, "eos_idle_timeout_s": 3.0,
                                                     "publish_markers": False, "overrides": list(FAST),
                                                     "window_overrides": list(FAST), **parameters})],
                  "processes", ros_domain_id, log_dir=tmp_path / "logs")
    try:
        graph.start()
        # a live graph warmed up (a camera's stream starts after it): the run worker has its models loaded
        wait_for(lambda: (graph.check(), "run worker ready" in graph.log_tail("reisom_optimizer", 1000))[1], 120.0,
                 "the optimizer's run worker")
        player = NodeSpec("player", parameters={"bag": str(bag), "rate": 1.0, "prime_s": 1.0,
                                                "wait_for_subscribers": ["/camera/color/camera_info=2",
                                                                         "/reisom/hand/estimates=1"],
                                                "wait_timeout_s": 120.0})
        graph.start([player])
        deadline = time.monotonic() + 300
        while probe.final_report() is None:
            graph.check()
            assert time.monotonic() < deadline, graph.log_tail("reisom_optimizer")
            time.sleep(0.1)
        report = probe.final_report()
        time.sleep(0.5)
    finally:
        graph.stop()
        probe.close()
    assert report["status"] == "ok", report["message"] + graph.log_tail("reisom_optimizer")
    assert len(probe.state_at) == timeline  # a hand state for every frame of the timeline
    with probe.lock:
        return report, list(states), frames, hand_frames, timeline, graph.log_tail("reisom_optimizer", 200)


def test_live_optimizer_at_real_rate_reconstructs_what_the_stages_processed(tmp_path, ros_domain_id):
    report, _, frames, hand_frames, timeline, _ = _live_run(tmp_path, ros_domain_id, final_run="all")
    assert report["num_frames"] == timeline, report["details"]["warnings"]  # camera frames, first..last hand frame
    live = report["details"]["live"]
    cov = live["coverage"]
    assert cov["hand"]["processed"] == hand_frames and cov["pose"]["processed"] == len(range(0, frames, 3))
    last_pose = max(range(0, frames, 3))  # 100 ms apart (within the 0.5 s gap): covered up to the last one
    assert cov["pose"]["duration_fraction"] == pytest.approx((last_pose + 1) / frames)
    assert live["reconstruction_coverage"]["duration_fraction"] > 0.9
    warnings = " ".join(report["details"]["warnings"])
    assert "object pose interpolated" in warnings and "camera pose interpolated" in warnings
    assert f"hand stage skipped {timeline - hand_frames} of {timeline} frames" in warnings
    assert live["latency_s"]["count"] == timeline and live["latency_s"]["median"] > 0
    assert live["windows"] >= 1 and live["frames_stated_before_final"] > 0  # states while the stream ran
    assert report["details"]["losses"]["interaction/steps"] > 0


def test_the_final_run_refines_only_the_frames_no_window_reached_and_keeps_the_windows_frames(tmp_path,
                                                                                             ros_domain_id):
    """final_run: unrefined (the default): the trajectory at the end of the stream has every frame; those a window
    published are as the window published them (its state again, same pose), and only the others went through
    the final run (final_only counts them)."""
    from reisom_core import topics as T

    report, states, _, _, timeline, log = _live_run(tmp_path, ros_domain_id)
    assert report["num_frames"] == timeline, report["details"]["warnings"]
    details, live = report["details"], report["details"]["live"]
    assert details["final_run"]["mode"] == "unrefined", log
    kept = details["final_run"]["frames_from_windows"]
    assert kept == live["frames_refined_by_windows"] > 0 and live["windows"] >= 1
    assert live.get("final_only", {}).get("frames", 0) == timeline - kept  # the rest: the final run's
    by_stamp: dict[int, list[np.ndarray]] = {}
    for stamp, frame, pose in states:
        if frame == T.FRAME_WORLD:
            by_stamp.setdefault(stamp, []).append(pose)
    # the final run's state of a frame (its last) is the window's (an earlier one) exactly where a window reached it
    same = sum(1 for poses in by_stamp.values() if len(poses) >= 2 and
               any(np.array_equal(poses[-1], p) for p in poses[:-1]))
    assert same >= kept, (same, kept, log)
    assert live["reconstruction_coverage"]["duration_fraction"] > 0.9


def test_perceived_states_go_out_in_the_scene_frame_before_the_object_is_known(tmp_path, ros_domain_id):
    """No object model or pose arrives (as in the first seconds of a live stream, before the object model is
    fused): every hand-stage frame with a detected hand still gets a state at once (those that came while the hand
    model loaded, once it is loaded), in the scene stage's frame, with frames the hand stage skipped between them
    interpolated; none is in world (no world frame yet)."""
    from reisom_core import topics as T
    from reisom_core.io import BagReader, BagWriter, convert

    from reisom_nodes.cli.bench.live import _Probe
    from reisom_nodes.graph import Graph, NodeSpec

    bag, frames = _thinned_bag(tmp_path)
    no_object = tmp_path / "no_object.mcap"
    hand_stamps = []
    with BagReader(bag) as reader, BagWriter(no_object) as writer:
        for raw in reader.raw_messages():
            if raw.topic in (T.OBJECT_MODEL.name, T.OBJECT_POSE.name, T.END_OF_SEQUENCE.name):
                continue
            writer.add(raw.topic, raw.msgtype, raw.data, raw.stamp_ns)
        for _, stamp, msg in reader.messages(T.HAND_ESTIMATES.name):
            if any(h.valid and h.side == "right" for h in convert.msg_to_hand_estimates(msg)):
                hand_stamps.append(stamp)
    assert len(hand_stamps) >= 6
    probe = _Probe(ros_domain_id)
    graph = Graph([NodeSpec("optimizer", parameters={"side": "right", "publish_markers": False,
                                                     "overrides": list(FAST)})], "processes", ros_domain_id,
                  log_dir=tmp_path / "logs")
    try:
        graph.start()
        # the states go out at once: the probe must have matched the optimizer's publisher before the first one
        wait_for(lambda: (graph.check(), probe.node.count_publishers(T.HAND_STATE.name))[1] > 0, 60.0,
                 "the probe to see the optimizer's hand-state publisher")
        player = NodeSpec("player", parameters={"bag": str(no_object), "rate": 1.0,
                                                "wait_for_subscribers": ["/camera/color/camera_info=1",
                                                                         "/reisom/hand/estimates=1"],
                                                "wait_timeout_s": 120.0})
        graph.start([player])
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            graph.check()
            with probe.lock:
                frame_of = dict(probe.state_frame)
            if graph.done(player.name) and set(frame_of) >= set(hand_stamps):
                break
            time.sleep(0.1)
    finally:
        graph.stop()
        probe.close()
    assert set(frame_of) >= set(hand_stamps), graph.log_tail("reisom_optimizer")  # every detected hand at once
    assert set(frame_of.values()) == {T.FRAME_SCENE}  # the thinned /tf is in reach of every frame: no camera frame
    # skipped frames between them, interpolated (those whose messages arrived before the next hand-stage frame's:
    # a new DDS reader delivers its first messages late, so early camera_info may come after the hand estimates)
    between = [s for s in frame_of if hand_stamps[0] < s < hand_stamps[-1] and s not in hand_stamps]
    assert between, (sorted(frame_of), hand_stamps)


def test_a_window_thread_runs_nicer_and_the_node_does_not():
    import os
    import threading

    from reisom_nodes.optimizer_node import nicer_this_thread

    before = os.getpriority(os.PRIO_PROCESS, 0)
    seen = {}

    def window():
        seen["error"] = nicer_this_thread(5)
        seen["nice"] = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    thread = threading.Thread(target=window)
    thread.start()
    thread.join(10)
    assert seen["error"] is None and seen["nice"] == min(before + 5, 19)
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == before  # the caller's thread as it was


def test_a_window_that_fails_unexpectedly_leaves_its_frames_to_the_final_run_and_the_node_goes_on(tmp_path,
                                                                                                  ros_domain_id):
    """Every window fails with a RuntimeError (its tensors on torch's meta device: a bug as far as the node can
    tell); the optimizer logs each, counts them in its report and the final run reconstructs every frame. Before,
    the first such window ended the optimizer node, and the stream's whole reconstruction with it."""
    report, _, _, _, timeline, log = _live_run(tmp_path, ros_domain_id, window_overrides=FAST + ["device=meta"])
    live = report["details"]["live"]
    assert report["num_frames"] == timeline, report["details"]["warnings"]
    assert live["window_failures"]["count"] >= 1 and "RuntimeError" in live["window_failures"]["first"]["error"]
    assert live.get("frames_refined_by_windows", 0) == 0, log
