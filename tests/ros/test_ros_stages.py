"""Offline planning (which stages are replayed from the bag, which run), graph files, and the perception nodes
end to end: ``reisom perceive`` runs all five of them on a raw camera bag and records one output per frame."""

from __future__ import annotations

import subprocess
import sys

import pytest

from reisom_core.errors import ConfigError, InputError

RAW = {"/camera/color/image_raw": 10, "/camera/depth/image_raw": 10, "/camera/color/camera_info": 10,
       "/reisom/prompt": 1}
PERCEPTION = {"/tf": 10, "/reisom/scene/cloud": 1, "/reisom/object/mask": 10, "/reisom/object/model": 1,
              "/reisom/object/pose": 10, "/reisom/hand/estimates": 10}


def test_plan_replays_recorded_stages():
    from reisom_nodes.stages import plan_offline

    plan = plan_offline({**RAW, **PERCEPTION})
    assert plan.run == [] and set(plan.replayed) == {"mask", "scene", "object_model", "object_pose", "hand"}
    assert "/reisom/hand/estimates" in plan.player_topics


def test_plan_computes_missing_stages_in_dependency_order():
    from reisom_nodes.stages import plan_offline

    only_hands = {**RAW, "/reisom/hand/estimates": 10}
    plan = plan_offline(only_hands)
    assert plan.run == ["scene", "mask", "object_model", "object_pose"]
    assert plan.replayed == ["hand"]
    assert "/tf" not in plan.player_topics and "/reisom/hand/estimates" in plan.player_topics
    forced = plan_offline({**RAW, **PERCEPTION}, force=("hand",))
    assert forced.run == ["hand"] and "/reisom/hand/estimates" not in forced.player_topics


def test_plan_names_missing_raw_input():
    from reisom_nodes.stages import plan_offline

    no_prompt = {k: v for k, v in RAW.items() if k != "/reisom/prompt"}
    with pytest.raises(InputError, match=r"/reisom/prompt.*mask stage"):
        plan_offline({**no_prompt, "/reisom/hand/estimates": 10})
    with pytest.raises(InputError, match="unknown stage"):
        plan_offline(RAW, force=("nope",))


def test_rgb_only_plan_takes_depth_from_the_scene_stage():
    """Without sensor depth the depth-using stages take the scene stage's estimated depth (the paper's
    SpatialTrackerV2 path); a scene backend that cannot estimate depth is refused before anything runs."""
    from pathlib import Path

    from reisom_nodes.offline import OfflineOptions, _depth_parameters, check_depth_source
    from reisom_nodes.perception_params import stage_parameters
    from reisom_nodes.stages import plan_offline, stages_for

    no_depth = {k: v for k, v in RAW.items() if k != "/camera/depth/image_raw"}
    plan = plan_offline({**no_depth, "/reisom/hand/estimates": 10})
    assert plan.depth_source == "estimated" and plan.run == ["scene", "mask", "object_model", "object_pose"]
    table = stages_for("estimated")
    assert "/camera/depth/image_raw" not in {t.name for t in table["scene"].inputs}
    assert "/reisom/scene/depth" in {t.name for t in table["object_pose"].inputs}
    params = _depth_parameters(plan)
    assert params["object_pose"] == {"depth_source": "estimated"} and params["scene"] == {}
    with pytest.raises(InputError, match=r"object_model, object_pose stage\(s\) need depth.*SpatialTrackerV2"):
        check_depth_source(plan, OfflineOptions(stage_parameters=stage_parameters("cpu", None)), Path("in.mcap"))
    check_depth_source(plan, OfflineOptions(stage_parameters=stage_parameters("foundation", None)), Path("in.mcap"))
    # a perception bag recorded on a GPU machine (poses + estimated depth) replays the scene stage here
    replay = plan_offline({**no_depth, "/tf": 10, "/reisom/scene/cloud": 1, "/reisom/scene/depth": 10})
    assert "scene" in replay.replayed and "scene" not in replay.run and "/reisom/scene/depth" in replay.player_topics
    check_depth_source(replay, OfflineOptions(stage_parameters=stage_parameters("cpu", None)), Path("in.mcap"))
    # poses without estimated depth: the optimizer can use them, the depth-using stages cannot
    no_est = plan_offline({**no_depth, **{k: v for k, v in PERCEPTION.items() if k != "/reisom/object/pose"}})
    assert no_est.run == ["scene", "object_pose"]
    # the CPU RGB-only default (static camera, given mesh): no stage takes depth; without a mesh it is refused
    cpu = plan_offline({**no_depth, "/reisom/hand/estimates": 10, "/reisom/object/model": 1}, estimates_depth=False)
    assert cpu.depth_source == "none" and cpu.run == ["scene", "mask", "object_pose"]
    assert all("/camera/depth/image_raw" not in {t.name for t in s.inputs + s.optional_inputs}
               for s in stages_for("none").values())
    assert _depth_parameters(cpu) == {"scene": {"depth_source": "none"},
                                      "mask": {"depth_source": "none", "use_depth": False},
                                      "object_pose": {"depth_source": "none"}}
    check_depth_source(cpu, OfflineOptions(stage_parameters=stage_parameters("cpu", None)), Path("in.mcap"))
    no_mesh = plan_offline({**no_depth, "/reisom/hand/estimates": 10}, estimates_depth=False)
    assert "object_model" in no_mesh.run
    with pytest.raises(InputError, match=r"no object mesh.*--mesh"):
        check_depth_source(no_mesh, OfflineOptions(stage_parameters=stage_parameters("cpu", None)), Path("in.mcap"))
    with pytest.raises(InputError, match="needs sensor depth"):  # the RGB-D odometry chosen explicitly
        check_depth_source(cpu, OfflineOptions(stage_parameters=stage_parameters("scene=rgbd_odometry", None)),
                           Path("in.mcap"))
    # estimated depth recorded in the bag is taken even with the CPU scene backend
    assert plan_offline({**no_depth, "/tf": 10, "/reisom/scene/depth": 10, "/reisom/hand/estimates": 10},
                        estimates_depth=False).depth_source == "estimated"
    sensor = plan_offline({**RAW, "/reisom/hand/estimates": 10})
    assert sensor.depth_source == "sensor" and _depth_parameters(sensor)["mask"] == {"depth_source": "sensor"}


def test_a_node_runs_as_nice_as_its_graph_file_says(tmp_path):
    """``nice`` of a node in a graph file: its process (processes mode) runs that much nicer than the launcher;
    the live graph makes the stages it interpolates nicer than the hand stage (not the object model: it comes
    once, and the object pose, the world frame and every window wait for it)."""
    import os

    from reisom_nodes.cli.bench.live import GRAPH
    from reisom_nodes.graph import _niced, load_graph_file

    specs, _, _ = load_graph_file(GRAPH)
    nice = {s.kind: s.nice for s in specs}
    assert nice["hand"] == 0 and nice["optimizer"] == 0  # (its windows: the run worker, window_nice)
    assert nice["object_model"] == 0  # a burst at the start that every object output waits for
    assert min(nice[k] for k in ("mask", "scene", "object_pose")) > 0
    mine = os.getpriority(os.PRIO_PROCESS, 0)
    proc = subprocess.Popen([sys.executable, "-c", "import os; print(os.getpriority(os.PRIO_PROCESS, 0))"],
                            stdout=subprocess.PIPE, text=True, preexec_fn=_niced(None, 5))
    out, _ = proc.communicate(timeout=30)
    assert int(out) == min(mine + 5, 19)
    assert _niced(None, 0) is None
    # in a session of its own (as every node of a graph runs) the session's autogroup is nicer too: with the
    # kernel's autogroups a nice value alone counts only inside its session, not against the hand stage's
    if not os.path.exists("/proc/self/autogroup"):
        pytest.skip("this kernel has no autogroups (/proc/self/autogroup): the process nice is all there is")
    proc = subprocess.Popen([sys.executable, "-c", "print(open('/proc/self/autogroup').read())"],
                            stdout=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=_niced(None, 5))
    out, _ = proc.communicate(timeout=30)
    assert out.split()[-1] == "5" and "nice" in out


def test_graph_file_errors(tmp_path):
    from reisom_nodes.graph import load_graph_file

    good = tmp_path / "g.yaml"
    good.write_text("mode: in_process\nnodes:\n  - kind: optimizer\n    parameters: {window_frames: 5}\n")
    specs, mode, domain = load_graph_file(good)
    assert mode == "in_process" and domain is None and specs[0].name == "reisom_optimizer"
    for text, match in (("nodes: []\n", "non-empty"), ("nodes:\n  - kind: teleport\n", "unknown node kind"),
                        ("nodes:\n  - kind: hand\n    bogus: 1\n", "unknown key"),
                        ("mode: fast\nnodes:\n  - kind: hand\n", "mode must be"),
                        ("nodes:\n  - kind: mask\n    nice: 25\n", r"nodes\[0\]: node mask: nice must be")):
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(ConfigError, match=match):
            load_graph_file(bad)


@pytest.mark.ros
@pytest.mark.slow
def test_perceive_runs_every_perception_node(tmp_path):
    synth = pytest.importorskip("reisom_core.synth")
    from reisom_core.io import BagReader

    seq = synth.generate_sequence(synth.SynthConfig(object="box", frames=12, width=128, height=96, task="lift",
                                                    seed=4, hand_model="open", raw_only=True))
    bag, _ = synth.write_synth_dir(tmp_path / "raw", seq, raw_only=True)
    out = tmp_path / "perception.mcap"
    proc = subprocess.run([sys.executable, "-m", "reisom_nodes.cli.main", "perceive", str(bag), "--out", str(out),
                           "--in-process"], capture_output=True, text=True, timeout=240, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with BagReader(out) as reader:
        counts = {t: i.count for t, i in reader.topics.items()}
    for topic in ("/reisom/object/mask", "/reisom/object/pose", "/reisom/hand/estimates", "/tf"):
        assert counts.get(topic) == 12, (topic, counts)
    assert counts.get("/reisom/object/model") == 1 and counts.get("/reisom/scene/cloud") == 1, counts
