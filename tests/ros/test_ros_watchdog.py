"""No hangs: a computed stage that stops publishing ends an offline run within a limit sized to the input (its
slowest frame so far, or the start-up allowance before its first frame) with a message naming the stage, its
topic and the frame, while a stage that waits for a busy upstream stage is not declared stalled. (The bag
mutants that used to hang a run, depth 1e30, 30 % NaN depth and an RGB frame stamped 0, go through the perception
stages in ``reisom bench faults``.)"""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.ros


class _Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def _watchdog(monkeypatch, frames: int = 10):
    import reisom_nodes.offline as offline
    from reisom_nodes.stages import Plan

    clock = _Clock()
    monkeypatch.setattr(offline.time, "monotonic", clock)
    options = offline.OfflineOptions(stall_first_s=30.0, stall_factor=10.0, stall_min_s=5.0)
    plan = Plan(run=["mask", "object_pose"], player_topics=[], depth_source="sensor")
    return offline._StageWatchdog(plan, frames, options), clock


def test_a_stage_that_stops_is_named_with_its_frame(monkeypatch):
    from reisom_nodes.graph import GraphError

    watchdog, clock = _watchdog(monkeypatch)
    for i in range(1, 4):  # both stages at 0.2 s a frame
        clock.t += 0.2
        watchdog.check({"/reisom/object/mask": i, "/reisom/object/pose": i})
    clock.t += 4.0  # within max(stall_min_s, 10 x 0.2 s): still waiting
    watchdog.check({"/reisom/object/mask": 4, "/reisom/object/pose": 3})
    clock.t += 4.9
    watchdog.check({"/reisom/object/mask": 4, "/reisom/object/pose": 3})
    clock.t += 0.2  # nothing from any stage for 5.1 s > stall_min_s (not 300 s)
    with pytest.raises(GraphError, match=r"stage object_pose stalled at frame 3 of 10: nothing new on "
                                         r"/reisom/object/pose for 9 s"):
        watchdog.check({"/reisom/object/mask": 4, "/reisom/object/pose": 3})


def test_waiting_on_a_busy_stage_is_not_a_stall_and_finished_stages_rest(monkeypatch):
    from reisom_nodes.graph import GraphError

    watchdog, clock = _watchdog(monkeypatch, frames=3)
    counts = {"/reisom/object/mask": 0, "/reisom/object/pose": 0}
    for _ in range(3):  # the mask stage takes 20 s a frame, the pose stage waits for it (no output meanwhile)
        clock.t += 20.0
        counts["/reisom/object/mask"] += 1
        watchdog.check(counts)
    clock.t += 100.0  # the mask stage is done (every frame); the pose stage stalled since its start
    with pytest.raises(GraphError, match="stage object_pose stalled at frame 0 of 3"):
        watchdog.check(counts)
    watchdog, clock = _watchdog(monkeypatch, frames=3)
    clock.t += 29.0
    watchdog.check({})  # start-up allowance before the first frame: stall_first_s
    clock.t += 2.0
    with pytest.raises(GraphError, match="stalled at frame 0 of 3"):
        watchdog.check({})


@pytest.fixture(scope="module")
def raw_mutants(tmp_path_factory):
    synth = pytest.importorskip("reisom_core.synth")
    from reisom_core.bench.faults.bag_mutants import mutate_raw_bag

    tmp = tmp_path_factory.mktemp("raw")
    raw, _ = synth.write_synth_dir(tmp / "raw", synth.generate_sequence(synth.SynthConfig(
        object="box", frames=12, width=96, height=72, task="lift", seed=2, hand_model="open", raw_only=True)))
    return mutate_raw_bag(raw, tmp / "mutants", 6, seed=0)  # the six faults that reach the stages


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["1e30 m", "NaN"])
def test_depth_that_used_to_hang_a_stage_ends_the_run(raw_mutants, tmp_path, capsys, fault):
    """Depth 1e30 on 5 % of a frame's pixels, or NaN on 30 % of every frame's (each once left a pose stage
    silent until a 300 s timeout), through every perception stage (``reisom perceive``): 1e30 pixels are
    invalid depth, so the run publishes every frame, in bounds; the NaN case ends too, either so or refused by
    the stage that cannot work with it, named (today: the object model, whose eroded mask keeps no depth)."""
    from reisom_core.bench.faults.bag_mutants import perception_in_bounds
    from reisom_nodes.cli.main import main

    mutant = next(m for m in raw_mutants if f"depth {fault}" in m.name)
    out = tmp_path / "perceived.mcap"
    code = main(["perceive", str(mutant.path), "--out", str(out), "--in-process", "--timeout", "600"])
    err = capsys.readouterr().err
    assert "Traceback" not in err, err[-2000:]
    if fault == "NaN" and code == 2:
        assert "error: node reisom_" in err and not out.exists(), err[-2000:]
        return
    assert code == 0, err[-2000:]
    assert perception_in_bounds(out, 12) == ""
