"""The CPU seconds of the live optimizer's window jobs, replayed from a ``reisom bench live --keep DIR`` recording.

The windows the optimizer ran (its log's "window up to N ns" lines) are rebuilt from the recorded inputs as the
node builds them (``window_span_or_wait`` on the recorded poses and hands, the context before them, the carry of
the previous window) and run one after another in this process after the run worker's warm-up, with the window
overrides. Prints per window its frames, CPU (``time.process_time``: load-independent, unlike wall time) and
``reconstruct()``'s stage timings, then the mean CPU per window of the named steps (``--sections``).

    PYTHONPATH=$PWD:$PWD/ros_ws/src/reisom_nodes python tools/live_window_cpu.py /tmp/keep --threads 1 --repeat 3

The recording holds what the stages published, so a replayed window can hold a few more frames than the live one
(the live buffers only had what had arrived). Not a test and not a timing benchmark: a tool to see where a
window's CPU goes.
"""

from __future__ import annotations

import argparse
import collections
import functools
import re
import sys
import time
from pathlib import Path

import numpy as np

SECTIONS = ("process_camera_track", "object_trajectory_step", "hand_in_scene_step", "farthest_point_subset",
            "FastHand", "contact_confirmed_grasp_frame", "interaction_stage_step", "grasping_stage_step",
            "world_frame_step", "optimize_grasping", "optimize_interaction", "accept_stage", "match_contacts",
            "check_offset", "trailing_ray_distance", "_take_back", "interaction_init", "object_sdf_grid")


def _instrument(acc: dict) -> None:
    """Wrap the named steps of reconstruct() and the job's preparation to add up their CPU and wall seconds."""
    import reisom_core.live.buffers as B
    import reisom_core.optim.reconstruct  # noqa: F401

    R = sys.modules["reisom_core.optim.reconstruct"]

    def wrap(mod, name):
        f = getattr(mod, name)

        @functools.wraps(f)
        def g(*a, **k):
            c, w = time.process_time(), time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                r = acc[name]
                r[0] += time.process_time() - c
                r[1] += time.perf_counter() - w
                r[2] += 1
        setattr(mod, name, g)

    for n in SECTIONS:
        if hasattr(R, n):
            wrap(R, n)
    wrap(B, "align_buffers")
    wrap(B, "sequence_from_buffers")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("keep", help="a `reisom bench live --keep` folder (live.mcap, reisom_optimizer.log)")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (RunJob.threads; 0: the default)")
    ap.add_argument("--timeline", default="camera", choices=("camera", "hand"))
    ap.add_argument("--repeat", type=int, default=1, help="replay the stream's windows this many times")
    ap.add_argument("--sections", action="store_true", help="the mean CPU per window of reconstruct()'s steps")
    args = ap.parse_args()

    from reisom_core import topics as T
    from reisom_core.configio import load_yaml
    from reisom_core.hand import load_hand_model
    from reisom_core.io import BagReader, convert
    from reisom_core.io.cdr import deserialize
    from reisom_core.live import run_worker as rw
    from reisom_core.live.buffers import ONCE, PER_FRAME, HandModelSpec, RunJob, reconstruct_buffers, scene_cam
    from reisom_core.live.windows import window_span_or_wait
    from reisom_core.optim import ReconstructConfig
    from reisom_core.optim.window_carry import WindowCarry
    from reisom_core.perception.stage_alignment import AlignmentConfig
    from reisom_nodes.optimizer_node import WINDOW_OVERRIDES
    from reisom_nodes.recorder import header_stamp_ns

    keep = Path(args.keep)
    per: dict[str, dict[int, bytes]] = {t.name: {} for t in PER_FRAME}
    once: dict[str, tuple[int, bytes]] = {}
    pose_valid, hand_seen = [], []
    once_names = [t.name for t in ONCE]
    with BagReader(keep / "live.mcap") as reader:
        for m in reader.raw_messages():
            if m.topic not in per and m.topic not in once_names:
                continue
            raw = bytes(m.data)
            typ = T.by_name(m.topic).msgtype
            if m.topic == T.TF.name:
                try:
                    scene_cam(raw)  # the scene stage's transforms only (not the optimizer's world -> object)
                except Exception:
                    continue
            stamp = header_stamp_ns(raw, typ)
            if m.topic in per:
                per[m.topic][stamp] = raw
                if m.topic == T.OBJECT_POSE.name and np.isfinite(
                        convert.pose_stamped_to_T(deserialize(raw, typ), m.topic)).all():
                    pose_valid.append(stamp)
                if m.topic == T.HAND_ESTIMATES.name and convert.msg_to_hand_estimates(deserialize(raw, typ), m.topic):
                    hand_seen.append(stamp)
            else:
                once[m.topic] = (stamp, raw)
    pose_valid.sort()
    hand_seen.sort()
    ends = [int(x) for x in re.findall(r"window up to (\d+) ns: \d+ frames",
                                       (keep / "reisom_optimizer.log").read_text())]
    print(f"{len(ends)} windows in the log; {len(per[T.HAND_ESTIMATES.name])} hand-stage frames, "
          f"{len(pose_valid)} object poses")
    config = load_yaml(ReconstructConfig, None, list(WINDOW_OVERRIDES))
    alignment = AlignmentConfig()
    models = {s: load_hand_model(s, kind="auto") for s in ("right", "left")}
    rw._warm_sdf()
    rw._warm_messages()
    rw._warm_adam()
    acc: dict = collections.defaultdict(lambda: [0.0, 0.0, 0])
    if args.sections:
        _instrument(acc)
    reach = int(alignment.max_gap_s * 1e9)
    for rep in range(args.repeat):
        carry, published, side_done, cpu = WindowCarry(), -1, None, []
        for end in ends:
            span = window_span_or_wait(end, published, 0.5, 1.0, pose_valid, alignment.hold_s, hand_seen)
            if isinstance(span, str):
                print(f"window up to {end} ns: waits for {span}")
                continue
            new_from, last = span
            start = new_from - int((0.5 if carry.grasp_stamp_s is None else 0.2) * 1e9)
            near = (T.TF.name, T.OBJECT_POSE.name)
            pf = {k: {s: r for s, r in v.items()
                      if start - (reach if k in near else 0) <= s <= last + (reach if k in near else 0)}
                  for k, v in per.items()}
            job = RunJob(pf, once, config, carry=carry, carried_side=side_done, timeline=args.timeline,
                         alignment=alignment, hand_model=HandModelSpec(),
                         **({"threads": args.threads} if args.threads else {}))  # (older code: no threads)
            out = reconstruct_buffers(job, lambda s: models[s])
            res = out.result
            carry, side_done = res.carry, res.hand.side
            published = max(published, int(round(res.stamps_s[-1] * 1e9)))
            cpu.append(out.cpu_s)
            print(f"[{rep}] window up to {end} ns: {res.num_frames} frames, CPU {out.cpu_s:.3f} s (wall "
                  f"{out.seconds:.3f}; prepare {out.prepare_s:.3f}, reconstruct() {out.optimize_s:.3f}) | "
                  + ", ".join(f"{k} {v:.3f}" for k, v in out.details["timings_s"].items()), flush=True)
        print(f"[{rep}] CPU per window: mean {np.mean(cpu):.3f} s, total {np.sum(cpu):.3f} s")
        if args.sections and cpu:
            for k, (c, w, n) in sorted(acc.items(), key=lambda x: -x[1][0]):
                print(f"    {k:30s} CPU {c / len(cpu):.3f} s  wall {w / len(cpu):.3f} s  calls {n / len(cpu):.1f}")
            acc.clear()
    return 0


if __name__ == "__main__":
    sys.exit(main())
