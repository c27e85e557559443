"""``reisom bench batch``: batch throughput with 1 and 2 Ray workers on short synthetic bags, and the per-item
overhead of Ray against a plain loop over the same items (target < 5 %), in one run on this machine."""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

NAME = "batch"
HELP = "reisom batch throughput (1 and 2 Ray workers) and Ray's per-item overhead vs a plain loop"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bags", type=int, default=8, help="number of generated bags")
    parser.add_argument("--frames", type=int, default=12, help="frames per generated bag")
    parser.add_argument("--size", default="96x72", help="image size of the generated bags")
    parser.add_argument("--workers", default="1,2", help="Ray worker counts to measure")
    parser.add_argument("--set", dest="overrides", action="append",
                        default=["interaction.steps=30", "grasping.steps=30", "sdf_resolution=32"],
                        metavar="KEY=VALUE", help="ReconstructConfig overrides of every item")
    parser.add_argument("--json", default=None, help="also write the figures here")


def _bags(root: Path, n: int, frames: int, size: str) -> list[Path]:
    from reisom_core import synth

    w, h = (int(v) for v in size.lower().split("x"))
    objects = ("box", "cylinder")
    tasks = ("lift", "move", "rotate", "place")
    bags = []
    for i in range(n):
        seq = synth.generate_sequence(synth.SynthConfig(object=objects[i % 2], frames=frames, width=w, height=h,
                                                        task=tasks[i % 4], seed=100 + i, hand_model="open"))
        bag, _ = synth.write_synth_dir(root / f"bag{i:02d}", seq)
        bags.append(bag)
    return bags


def _run(bags: list[Path], out: Path, engine: str, workers: int, overrides: list[str]) -> dict:
    from reisom_core.batch import load_items

    from reisom_nodes.batch import BatchOptions, run_batch

    args = ["--backend", "cpu", "--hand-model", "auto"]
    for o in overrides:
        args += ["--set", o]
    options = BatchOptions(engine=engine, workers=workers, reconstruct_args=args, progress=False, merge=False)
    t0 = time.monotonic()
    report = run_batch(load_items(bags), out, options)
    wall = time.monotonic() - t0
    item_s = [o.seconds for o in report.items.values()]
    return {"engine": engine, "workers": workers, "wall_s": wall, "items": len(item_s),
            "ok": len(report.ok), "items_per_min": 60.0 * len(item_s) / wall,
            "item_s_mean": sum(item_s) / len(item_s)}


def run(args: argparse.Namespace) -> int:
    workers = [int(w) for w in args.workers.split(",") if w.strip()]
    with tempfile.TemporaryDirectory(prefix="reisom-bench-batch-") as tmp:
        tmp = Path(tmp)
        print(f"generating {args.bags} bags ({args.frames} frames, {args.size}) ...", flush=True)
        bags = _bags(tmp / "bags", args.bags, args.frames, args.size)
        rows = [_run(bags, tmp / "loop", "loop", 1, args.overrides)]
        for w in workers:
            rows.append(_run(bags, tmp / f"ray{w}", "ray", w, args.overrides))
    base = rows[0]
    print(f"\nreisom bench batch: {args.bags} bags x {args.frames} frames {args.size} on {os.cpu_count()} CPUs "
          f"(the same items each run; every item is a `reisom reconstruct` child process)")
    print(f"{'run':<14}{'wall s':>9}{'items/min':>11}{'s/item':>9}{'speed-up':>10}{'ok':>5}")
    for r in rows:
        name = "plain loop" if r["engine"] == "loop" else f"ray x{r['workers']}"
        print(f"{name:<14}{r['wall_s']:>9.1f}{r['items_per_min']:>11.2f}{r['wall_s'] / r['items']:>9.2f}"
              f"{base['wall_s'] / r['wall_s']:>10.2f}{r['ok']:>5}")
    ray1 = next((r for r in rows if r["engine"] == "ray" and r["workers"] == 1), None)
    figures = {"rows": rows}
    if ray1 is not None:
        overhead = (ray1["wall_s"] - base["wall_s"]) / base["items"]
        pct = 100.0 * (ray1["wall_s"] - base["wall_s"]) / base["wall_s"]
        figures.update({"ray_overhead_s_per_item": overhead, "ray_overhead_pct": pct})
        print(f"Ray overhead vs plain loop (1 worker): {overhead:+.2f} s/item ({pct:+.1f} %; target < 5 %)")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    return 0
