"""Compare `reisom bench accuracy` runs made on the same seeds (e.g. before / after a change): per variant, the
distributions (mean / median / worst) of MRPE ratio, IV, MPJPE and JM, and how many sequences came out worse than
their input (the bench's own rule, reisom_core.bench.accuracy.worse_than_input). Prints markdown.

    python tools/compare_accuracy.py before/results.json after/results.json --labels before,after

A run may be several results.json joined by "+" (e.g. two seed bases of the same code): their sequences are pooled.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reisom_core.bench.accuracy import distribution, worse_than_input  # noqa: E402


def _per_variant(results: dict) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for e in results["sequences"]:
        if "rows" in e:
            out.setdefault(e["variant"], []).append(e)
    return out


def _seeds(entries: list[dict]) -> list[tuple[int, str]]:
    return sorted((int(e["seed"]), e["profile"]) for e in entries)


def _fmt(d: dict, nd: int = 2) -> str:
    return f"{d['mean']:.{nd}f} / {d['median']:.{nd}f} / {d['max']:.{nd}f}"


def compare_markdown(runs: list[dict], labels: list[str]) -> str:
    per = [_per_variant(r) for r in runs]
    variants = [v for v in per[0] if all(v in p for p in per)]
    bases = ", ".join(f"{lab} {r.get('seed_base')}" for lab, r in zip(labels, runs))
    lines = [f"Seed bases: {bases}. "
             "Cells: mean / median / worst over the sequences; reisom on the input's frames (reisom_common), except "
             "the all-visible MRPE ratio (the paper's row). Worse than input: MRPE > 1.05x input (and > 1.1x), IV > "
             "the GT-wrist input's, MPJPE > input + 0.5 mm, JM > 1.001x input.", "",
             "| Variant | run | n | MRPE ratio | MRPE ratio all visible | IV reisom cm³ | MPJPE in → out | JM in → out | "
             "worse: MRPE 1.05x / 1.1x / IV / MPJPE / JM |",
             "|---|---|---|---|---|---|---|---|---|"]
    for v in variants:
        if len({tuple(_seeds(p[v])) for p in per}) != 1:
            lines.append(f"| {v} | - | - | the runs did not use the same seeds | | | | |")
            continue
        for lab, p in zip(labels, per):
            es = p[v]
            ratio = distribution([e["rows"]["reisom_common"]["mrpe_mm"] / e["rows"]["input"]["mrpe_mm"] for e in es])
            ratio_all = distribution([e["rows"]["reisom"]["mrpe_mm"] / e["rows"]["input"]["mrpe_mm"] for e in es])
            iv = distribution([e["rows"]["reisom_common"]["iv_mean_cm3"] for e in es])
            mi = distribution([e["rows"]["input"]["mpjpe_mm"] for e in es])
            mo = distribution([e["rows"]["reisom_common"]["mpjpe_mm"] for e in es])
            ji = distribution([e["rows"]["input"]["jm"] for e in es])
            jo = distribution([e["rows"]["reisom_common"]["jm"] for e in es])
            w = [worse_than_input(e["rows"]) for e in es]
            cnt = " / ".join(str(int(np.sum([f[k] for f in w]))) for k in ("mrpe", "mrpe_1.1", "iv", "mpjpe", "jm"))
            lines.append(f"| {v} | {lab} | {len(es)} | {_fmt(ratio)} | {_fmt(ratio_all)} | {_fmt(iv)} | "
                         f"{mi['mean']:.2f} → {_fmt(mo)} | {ji['mean']:.2f} → {_fmt(jo)} | {cnt} of {len(es)} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", nargs="+", help="results.json of each run (several joined by '+': pooled)")
    ap.add_argument("--labels", help="comma-separated run labels (default: run1, run2, ...)")
    a = ap.parse_args(argv)
    labels = a.labels.split(",") if a.labels else [f"run{i + 1}" for i in range(len(a.results))]
    if len(labels) != len(a.results):
        ap.error("--labels needs one label per results file")
    runs = []
    for arg in a.results:
        parts = [json.loads(Path(p).read_text(encoding="utf-8")) for p in arg.split("+")]
        for p, r in zip(arg.split("+"), parts):
            if any("rows" in e and "reisom_common" not in e["rows"] for e in r.get("sequences", [])):
                ap.error(f"{p}: its sequences have no 'reisom_common' row (the reconstruction on the input's frames; "
                         "results written before that row existed): rerun `reisom bench accuracy` on those seeds "
                         "with this code to compare them")
        runs.append({"seed_base": "+".join(str(r.get("seed_base")) for r in parts),
                     "sequences": [e for r in parts for e in r["sequences"]]})
    sys.stdout.write(compare_markdown(runs, labels))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
