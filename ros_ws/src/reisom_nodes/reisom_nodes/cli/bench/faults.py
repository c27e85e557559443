"""``reisom bench faults``: a seeded fault campaign, bounded in count and time: hostile MANO pickles (crafted +
random mutations of an official-structure pkl, each loaded in a worker process), bag mutants of a bag with every
perception topic (stamp flips, deleted/duplicated messages, absurd values, damaged files) each reconstructed by
``reisom reconstruct`` (the optimizer meets the fault), and mutants of a short raw RGB-D bag (absurd, infinite,
negative or NaN depth, an uncalibrated camera, a wrong image size, broken stamps, damaged files) each run through
every perception stage by ``reisom perceive``. Prints the count per outcome; target: 0 crashes, 0 tracebacks,
0 hangs, 0 silent wrong successes."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

NAME = "faults"
HELP = "seeded fault campaign (MANO pickles + bag mutants): counts of crashes, tracebacks, hangs, silent successes"

FAST = ["--set", "interaction.steps=30", "--set", "grasping.steps=30", "--set", "sdf_resolution=32"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--pickles", type=int, default=100, help="random pkl mutants (plus the crafted cases)")
    parser.add_argument("--bags", type=int, default=8, help="bag mutants, each one reconstruct run")
    parser.add_argument("--bag", default=None, help="bag to mutate (default: a 12-frame synthetic sequence with "
                                                    "every perception topic, generated now)")
    parser.add_argument("--raw-bags", type=int, default=8,
                        help="raw RGB-D bag mutants, each one perceive run through every perception stage")
    parser.add_argument("--raw-bag", default=None, help="raw bag to mutate (default: a 12-frame synthetic raw-only "
                                                        "RGB-D sequence, generated now)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--run-timeout", type=float, default=300.0,
                        help="a reconstruct run taking longer counts as a hang, s")
    parser.add_argument("--time-limit", type=float, default=3600.0, help="stop starting bag runs after this, s")
    parser.add_argument("--json", default=None, help="also write every outcome here")


def _pickle_campaign(tmp: Path, count: int, seed: int) -> list[dict]:
    from reisom_core.bench.faults.pickle_mutants import crafted_cases, random_mutants
    from reisom_core.bench.faults.probe import classify_files

    marker = tmp / "code_ran"
    cases = {**crafted_cases(marker), **random_mutants(count, seed)}
    files = {}
    for i, (name, data) in enumerate(cases.items()):
        files[name] = tmp / f"pkl_{i:04d}" / "MANO_RIGHT.pkl"
        files[name].parent.mkdir()
        files[name].write_bytes(data)
    rows = []
    for p in classify_files(files):
        outcome = p.outcome
        if outcome == "ok" and not p.name.startswith("random_"):
            outcome = "silent wrong success"  # a crafted case must never load
        rows.append({"kind": "pickle", "name": p.name, "outcome": outcome, "detail": p.detail[:300]})
        files[p.name].unlink()
    if marker.exists():
        rows.append({"kind": "pickle", "name": "code execution", "outcome": "crash",
                     "detail": "a crafted pickle ran code"})
    return rows


def _synth_bag(tmp: Path, raw_only: bool = False) -> Path:
    from reisom_core import synth

    seq = synth.generate_sequence(synth.SynthConfig(object="box", frames=12, width=96, height=72, task="lift",
                                                    seed=2, hand_model="open", raw_only=raw_only))
    bag, _ = synth.write_synth_dir(tmp / ("synth_raw" if raw_only else "synth"), seq)
    return bag


def _classify_run(mutant, proc: subprocess.CompletedProcess | None, out: Path, frames: int,
                  perceived: bool = False) -> tuple[str, str]:
    """The outcome of one run; ``perceived``: a ``reisom perceive`` run (its output is a perception bag, checked
    for every frame and in-bounds values) instead of ``reisom reconstruct``."""
    from reisom_core.bench.faults.bag_mutants import perception_in_bounds, result_in_bounds

    if proc is None:
        return "hang", "no end within the run timeout"
    err = proc.stderr or ""
    if proc.returncode < 0:
        return "crash", f"killed by signal {-proc.returncode}"
    if "Traceback" in err or proc.returncode == 1:
        return "traceback", err[-400:]
    if proc.returncode != 0:
        if mutant.expect == "mask":
            return "refused (masking expected)", err.strip().splitlines()[-1][:300] if err.strip() else ""
        return "refused", err.strip().splitlines()[-1][:300] if err.strip() else ""
    if perceived:
        wrong = perception_in_bounds(out, frames)
        if wrong:
            return "silent wrong success", wrong
        if mutant.expect == "refuse":
            return "silent wrong success", "exit 0 on input that must be refused"
        return "ok (masked, in bounds)" if mutant.expect == "mask" else "ok", ""
    summary = json.loads((out / "summary.json").read_text())
    wrong = result_in_bounds(out)
    done = summary.get("num_frames")
    if wrong or done != frames:
        return "silent wrong success", wrong or f"{done} of {frames} frames, exit 0"
    if mutant.expect == "refuse":
        return "silent wrong success", "exit 0 on input that must be refused"
    if mutant.expect == "mask" and not any(mutant.warning in w for w in summary.get("warnings", [])):
        return "silent wrong success", f"exit 0 without a warning containing {mutant.warning!r}"
    return "ok (masked with warning)" if mutant.expect == "mask" else "ok", ""


def _bag_campaign(tmp: Path, args: argparse.Namespace, t_start: float, raw: bool = False) -> list[dict]:
    """``raw``: mutants of a raw RGB-D bag through ``reisom perceive`` (every perception stage computed);
    otherwise mutants of a bag with every perception topic through ``reisom reconstruct``."""
    from reisom_core.bench.faults.bag_mutants import mutate_bag, mutate_raw_bag
    from reisom_core.io.frame_plan import frame_plan

    given = args.raw_bag if raw else args.bag
    src = Path(given) if given else _synth_bag(tmp, raw_only=raw)
    frames = frame_plan(src).frames
    kind = "raw bag" if raw else "bag"
    mutants = mutate_raw_bag(src, tmp / "raw_bags", args.raw_bags, args.seed) if raw else \
        mutate_bag(src, tmp / "bags", args.bags, args.seed)
    rows = []
    for mutant in mutants:
        if time.monotonic() - t_start > args.time_limit:
            rows.append({"kind": kind, "name": mutant.name, "outcome": "skipped (time limit)", "detail": ""})
            continue
        out = tmp / "runs" / (mutant.path.stem + (".mcap" if raw else ""))
        out.parent.mkdir(parents=True, exist_ok=True)
        cmd = ["perceive", str(mutant.path), "--out", str(out)] if raw else \
            ["reconstruct", str(mutant.path), "--out", str(out), *FAST]
        t0 = time.monotonic()
        try:
            proc = subprocess.run([sys.executable, "-m", "reisom_nodes.cli.main", *cmd],
                                  capture_output=True, text=True, timeout=args.run_timeout, stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            proc = None  # subprocess.run killed it (and its nodes die with it: PR_SET_PDEATHSIG)
        outcome, detail = _classify_run(mutant, proc, out, frames, perceived=raw)
        if mutant.expect == "refuse-or-same" and outcome in ("refused", "silent wrong success") \
                and proc is not None and proc.returncode == 0 and "exit 0 on input" in detail:
            outcome, detail = "ok", "the flipped bit changed nothing the run checks"
        rows.append({"kind": kind, "name": mutant.name, "outcome": outcome, "detail": detail,
                     "seconds": round(time.monotonic() - t0, 1)})
        print(f"  {kind:7s}  {outcome:28s} {mutant.name}  ({time.monotonic() - t0:.0f} s) {detail[:120]}", flush=True)
    return rows


def run(args: argparse.Namespace) -> int:
    t_start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="reisom_bench_faults_") as name:
        tmp = Path(name)
        rows = _pickle_campaign(tmp, args.pickles, args.seed)
        c = Counter(r["outcome"] for r in rows)
        print(f"MANO pickles: {len(rows)} ({sum(1 for r in rows if not r['name'].startswith('random_'))} crafted): "
              + ", ".join(f"{k} {v}" for k, v in sorted(c.items())), flush=True)
        for r in rows:
            if r["outcome"] not in ("ok", "refused"):
                print(f"  pkl  {r['outcome']:28s} {r['name']}: {r['detail'][:200]}")
        if args.bags > 0:
            rows += _bag_campaign(tmp, args, t_start)
        if args.raw_bags > 0:
            rows += _bag_campaign(tmp, args, t_start, raw=True)
    bad = ("crash", "traceback", "hang", "silent wrong success")
    total = Counter(r["outcome"] for r in rows)
    by_kind = {k: Counter(r["outcome"] for r in rows if r["kind"] == k) for k in ("pickle", "bag", "raw bag")}
    for kind, counter in by_kind.items():
        print(f"{kind:8s} " + ", ".join(f"{k} {v}" for k, v in sorted(counter.items())))
    print("targets (0 each): " + ", ".join(f"{b} {total.get(b, 0)}" for b in bad)
          + f"; {time.monotonic() - t_start:.0f} s")
    if args.json:
        from reisom_core.io.atomic import atomic_write_text

        atomic_write_text(Path(args.json), json.dumps(rows, indent=2) + "\n")
    return 0
