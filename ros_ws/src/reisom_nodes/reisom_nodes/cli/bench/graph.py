"""``reisom bench graph``: the same reconstruction called in-process and run through the ROS 2 node graph
(transport overhead, target < 10 %), plus bag play -> record throughput over loopback DDS, in one run."""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

NAME = "graph"
HELP = "node-graph overhead vs an in-process reconstruction, and bag play/record throughput (msgs/s, MB/s)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bag", default=None, help="input bag with perception topics (default: a synthetic "
                                                    "sequence generated now)")
    parser.add_argument("--frames", type=int, default=30, help="frames of the generated sequence")
    parser.add_argument("--size", default="320x240", help="image size of the generated sequence")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="ReconstructConfig override (repeatable), e.g. interaction.steps=100")
    parser.add_argument("--json", default=None, help="also write the figures here")
    parser.add_argument("--markers", action="store_true",
                        help="let the optimizer node publish its mesh markers too (work the in-process call skips)")


def _synth_bag(tmp: Path, frames: int, size: str) -> Path:
    from reisom_core import synth

    w, h = (int(v) for v in size.lower().split("x"))
    seq = synth.generate_sequence(synth.SynthConfig(object="ycb:006_mustard_bottle", frames=frames, width=w,
                                                    height=h, task="lift", seed=0))
    bag, _ = synth.write_synth_dir(tmp / "synth", seq)
    return bag


def _throughput(bag: Path, tmp: Path) -> dict:
    """Player (child process, rate 0) -> recorder (this process) of every topic of ``bag``."""
    from reisom_core.io import BagReader

    from reisom_nodes.graph import Graph, NodeSpec
    from reisom_nodes.run_scope import RunScope

    with BagReader(bag) as reader:
        topics = [t for t, info in reader.topics.items() if info.count]
        total = sum(reader.topics[t].count for t in topics)
        size = sum(len(m.data) for m in reader.raw_messages(topics))
    scope = RunScope.acquire()
    out = tmp / "throughput.mcap"
    local = Graph([NodeSpec("recorder", parameters={"output": str(out), "topics": topics, "offline": True,
                                                    "stamp_source": "header"})], "in_process", scope=scope)
    graph = Graph([], "processes", scope=scope)
    try:
        local.start()
        recorder = local.nodes["reisom_recorder"]
        first = [None]
        t_start = time.monotonic()
        graph.start([NodeSpec("player", parameters={"bag": str(bag), "rate": 0.0, "offline": True,
                                                    "end_of_sequence": False,
                                                    "wait_for_subscribers": [f"{t}=1" for t in topics]})])
        while sum(recorder.counts().values()) < total:
            graph.check()
            if first[0] is None and recorder.counts():
                first[0] = time.monotonic()
            if time.monotonic() - t_start > 300:
                raise RuntimeError(f"throughput run stalled at {sum(recorder.counts().values())}/{total} messages")
            time.sleep(0.002)
        t_end = time.monotonic()
        t_write = time.monotonic()
        recorder.finish()
        write_s = time.monotonic() - t_write
    finally:
        graph.stop()
        local.stop()
        scope.release()
    span = t_end - (first[0] or t_start)
    return {"messages": total, "megabytes": round(size / 1e6, 2), "seconds": round(span, 3),
            "msgs_per_s": round(total / span, 1), "mb_per_s": round(size / 1e6 / span, 1),
            "record_write_s": round(write_s, 3)}


def run(args: argparse.Namespace) -> int:
    from reisom_core.configio import load_yaml, to_dict
    from reisom_core.io.sequence_bag import read_perception_sequence
    from reisom_core.optim import ReconstructConfig
    from reisom_core.optim.reconstruct import reconstruct

    from reisom_nodes.offline import OfflineOptions, reconstruct_offline

    # One torch intra-op thread unless asked otherwise: with 2 threads on a busy 2-core machine the OpenMP
    # threads contend and one reconstruction takes up to 10x longer (measured), which would drown the comparison.
    if not any(o.startswith("num_threads=") for o in args.overrides):
        args.overrides = [*args.overrides, "num_threads=1"]
    config = load_yaml(ReconstructConfig, None, args.overrides)
    figures: dict = {"config_overrides": args.overrides}
    with tempfile.TemporaryDirectory(prefix="reisom_bench_graph_") as tmp_name:
        tmp = Path(tmp_name)
        bag = Path(args.bag) if args.bag else _synth_bag(tmp, args.frames, args.size)
        figures["bag"] = str(bag)

        def direct() -> float:
            t0 = time.monotonic()
            seq = read_perception_sequence(bag)
            result = reconstruct(seq, config)
            figures["frames"] = result.num_frames
            return time.monotonic() - t0

        # Baseline: the first reconstruct() of this process (cold, as the optimizer node's is), main thread.
        base_s = direct()
        figures["in_process_s"] = round(base_s, 2)
        print(f"in-process reconstruct (read bag + optimize, cold): {base_s:.2f} s", flush=True)

        for mode in ("processes", "in_process"):
            # markers off: the same work as the in-process call (mesh markers are extra output, timed below)
            options = OfflineOptions(mode=mode, optimizer_parameters={"overrides": list(args.overrides),
                                                                      "publish_markers": args.markers},
                                     progress=False, previews=False)
            t0 = time.monotonic()
            run_ = reconstruct_offline(bag, tmp / f"result_{mode}", options, to_dict(config))
            wall = time.monotonic() - t0
            overhead = 100.0 * (wall - base_s) / base_s
            figures[f"graph_{mode}_s"] = round(wall, 2)
            figures[f"graph_{mode}_overhead_pct"] = round(overhead, 1)
            figures[f"graph_{mode}_phases_s"] = {k: round(v, 2) for k, v in run_.seconds.items()}
            phases = ", ".join(f"{k} {v:.1f} s" for k, v in run_.seconds.items())
            print(f"node graph ({mode}): {wall:.2f} s = {overhead:+.1f} % vs in-process ({phases})", flush=True)

        figures["play_record"] = _throughput(bag, tmp)
        tp = figures["play_record"]
        print(f"bag play -> record over loopback: {tp['messages']} msgs, {tp['megabytes']} MB in {tp['seconds']} s "
              f"= {tp['msgs_per_s']} msgs/s, {tp['mb_per_s']} MB/s (bag write {tp['record_write_s']} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    return 0
