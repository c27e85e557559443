"""The paper's accuracy benchmark on synthetic ground truth: for each preset (dexycb, hoi4d) generate sequences,
run ``reisom_core.optim.reconstruct`` in-process on their simulated perception, score the HaPTIC-like input, the
input with the ground-truth wrist (dagger) and the reconstruction, and run Table 1's loss ablation on dexycb.
Writes ``results.json`` (every sequence's rows and the means) and ``tables.md`` (the paper's tables, its values
beside ours).

Ablation rows follow Table 1 (L_con, L_sdf, L_reg, L_sm; row 1 = the unoptimized input, row 2 = contact only with
translation-only optimization); the toggles act on the interaction stage, the grasping stage keeps its defaults.
Sequence i of preset p uses seed ``SEED_BASE[p] + i`` and object ``OBJECTS[p][i % len]``; a seed whose object
cannot be grasped (no verified grasp found) is replaced by the next seed, and the replacement is recorded.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from reisom_core.errors import ConfigError, InputError
from reisom_core.metrics import METRIC_KEYS
from reisom_core.hand import load_hand_model
from reisom_core.io.atomic import atomic_write_json, atomic_write_text
from reisom_core.optim.config import LossTermsConfig, ReconstructConfig
from reisom_core.optim.reconstruct import reconstruct
from reisom_core.synth import SynthConfig, generate_sequence
from reisom_core.evaluation import evaluate_against_gt, json_safe

# The paper's Table 2 (comparison) and Table 1 (ablation on DexYCB), copied from
# "Reconstructing In-Scene Object Manipulation from Video" (the paper in shared/paper), sec. 4.
# Units: MPJPE mm, MRPE mm, IV cm^3, ID mm, JM (the paper's unit label "mm/s^3"); None = "-".
PAPER_COMPARISON: dict[str, dict[str, dict[str, float | None]]] = {
    "hoi4d": {
        "input": dict(mpjpe_mm=19.15, mrpe_mm=137.63, iv_mean_cm3=None, iv_max_cm3=None, id_mean_mm=None,
                      id_max_mm=None, jm=1.50),
        "dagger": dict(mpjpe_mm=19.15, mrpe_mm=None, iv_mean_cm3=3.53, iv_max_cm3=10.15, id_mean_mm=10.22,
                       id_max_mm=29.31, jm=3.22),
        "reisom": dict(mpjpe_mm=20.48, mrpe_mm=64.10, iv_mean_cm3=0.46, iv_max_cm3=4.34, id_mean_mm=3.68,
                       id_max_mm=24.24, jm=2.38),
    },
    "dexycb": {
        "input": dict(mpjpe_mm=7.88, mrpe_mm=150.72, iv_mean_cm3=None, iv_max_cm3=None, id_mean_mm=None,
                      id_max_mm=None, jm=0.82),
        "dagger": dict(mpjpe_mm=7.88, mrpe_mm=None, iv_mean_cm3=8.91, iv_max_cm3=14.25, id_mean_mm=15.14,
                       id_max_mm=35.69, jm=0.71),
        "reisom": dict(mpjpe_mm=7.67, mrpe_mm=45.71, iv_mean_cm3=0.14, iv_max_cm3=0.98, id_mean_mm=7.72,
                       id_max_mm=35.45, jm=1.96),
    },
}


@dataclass(frozen=True)
class AblationRow:
    """One row of Table 1: which interaction-stage losses are on."""

    con: bool
    sdf: bool
    reg: bool
    sm: bool
    translation_only: bool = False
    optimized: bool = True  # row 1 is the unoptimized input


ABLATION_ROWS = (
    AblationRow(False, False, False, False, optimized=False),
    AblationRow(True, False, False, False, translation_only=True),
    AblationRow(False, True, True, True),
    AblationRow(True, False, True, True),
    AblationRow(True, True, False, True),
    AblationRow(True, True, True, False),
    AblationRow(True, True, True, True),
)
PAPER_ABLATION: tuple[dict[str, float | None], ...] = (
    dict(mpjpe_mm=7.88, mrpe_mm=150.72, iv_mean_cm3=None, iv_max_cm3=None, id_mean_mm=None, id_max_mm=None, jm=0.82),
    dict(mpjpe_mm=7.88, mrpe_mm=53.91, iv_mean_cm3=5.57, iv_max_cm3=7.13, id_mean_mm=13.42, id_max_mm=36.12, jm=0.99),
    dict(mpjpe_mm=7.83, mrpe_mm=149.67, iv_mean_cm3=0.01, iv_max_cm3=0.07, id_mean_mm=0.36, id_max_mm=2.50, jm=0.67),
    dict(mpjpe_mm=7.52, mrpe_mm=43.98, iv_mean_cm3=6.71, iv_max_cm3=8.15, id_mean_mm=14.83, id_max_mm=39.75, jm=1.36),
    dict(mpjpe_mm=27.04, mrpe_mm=50.11, iv_mean_cm3=0.19, iv_max_cm3=1.07, id_mean_mm=5.14, id_max_mm=30.77, jm=1.51),
    dict(mpjpe_mm=7.49, mrpe_mm=40.92, iv_mean_cm3=0.08, iv_max_cm3=0.74, id_mean_mm=5.20, id_max_mm=28.93, jm=9.53),
    dict(mpjpe_mm=7.67, mrpe_mm=45.71, iv_mean_cm3=0.14, iv_max_cm3=0.98, id_mean_mm=7.72, id_max_mm=35.45, jm=1.96),
)

# DexYCB's 20 YCB objects; HOI4D's rigid categories (ToyCar, Mug, Bottle, Bowl, Kettle, Knife) by their nearest
# YCB scans (toy airplane, mug, bottles, bowl, pitcher, knife).
OBJECTS = {
    "dexycb": ("ycb:002_master_chef_can", "ycb:003_cracker_box", "ycb:004_sugar_box", "ycb:005_tomato_soup_can",
               "ycb:006_mustard_bottle", "ycb:007_tuna_fish_can", "ycb:008_pudding_box", "ycb:009_gelatin_box",
               "ycb:010_potted_meat_can", "ycb:011_banana", "ycb:019_pitcher_base", "ycb:021_bleach_cleanser",
               "ycb:024_bowl", "ycb:025_mug", "ycb:035_power_drill", "ycb:036_wood_block", "ycb:037_scissors",
               "ycb:040_large_marker", "ycb:052_extra_large_clamp", "ycb:061_foam_brick"),
    "hoi4d": ("ycb:072-a_toy_airplane", "ycb:025_mug", "ycb:006_mustard_bottle", "ycb:024_bowl",
              "ycb:019_pitcher_base", "ycb:032_knife", "ycb:021_bleach_cleanser", "ycb:022_windex_bottle"),
}
SEED_BASE = {"dexycb": 10_000, "hoi4d": 20_000}
SUITES = {"quick": (2, 2), "full": (120, 120)}  # sequences per preset, ablation sequences (dexycb)


@dataclass
class AccuracyConfig:
    """What the benchmark runs; ``suite`` sets the counts (quick: 2 per preset, full: 120 like the paper)."""

    suite: str = "quick"
    presets: tuple[str, ...] = ("dexycb", "hoi4d")
    sequences: int | None = None  # per preset; None = the suite's
    ablation_sequences: int | None = None  # dexycb sequences that also run Table 1's rows; None = the suite's
    width: int = 320
    height: int = 240
    max_seed_retries: int = 5
    metric_frame_stride: int = 1
    num_threads: int = 1


def _nanmean(values: list[float]) -> float:
    arr = np.asarray([v for v in values if v is not None and not math.isnan(v)], dtype=np.float64)
    return float(arr.mean()) if len(arr) else float("nan")


def _mean_rows(rows: list[dict[str, float]]) -> dict[str, float]:
    return {m: _nanmean([r[m] for r in rows]) for m in METRIC_KEYS}


def run_accuracy(config: AccuracyConfig, log: Callable[[str], None] = print) -> dict:
    """Run the benchmark; returns the results.json document (see the module docstring)."""
    import torch

    if config.suite not in SUITES:
        raise ConfigError(f"accuracy suite must be one of {sorted(SUITES)}, got {config.suite!r}")
    n_seq, n_abl = SUITES[config.suite]
    n_seq = config.sequences if config.sequences is not None else n_seq
    n_abl = min(config.ablation_sequences if config.ablation_sequences is not None else n_abl, n_seq)
    if config.num_threads > 0:
        torch.set_num_threads(config.num_threads)
    hand_model = load_hand_model("right")
    log(f"hand model: {hand_model.name}")
    sequences = []
    t_all = time.perf_counter()
    for preset in config.presets:
        if preset not in OBJECTS:
            raise ConfigError(f"unknown preset {preset!r}; expected one of {sorted(OBJECTS)}")
        for i in range(n_seq):
            obj = OBJECTS[preset][i % len(OBJECTS[preset])]
            seed = SEED_BASE[preset] + i
            seq = None
            skipped = []
            for retry in range(config.max_seed_retries):
                s = seed + 100_000 * retry
                try:
                    seq = generate_sequence(SynthConfig(object=obj, seed=s, profile=preset, width=config.width,
                                                        height=config.height), hand_model=hand_model)
                    seed = s
                    break
                except InputError as exc:
                    skipped.append({"seed": s, "reason": str(exc)})
                    log(f"  {preset} #{i} {obj} seed {s}: skipped ({exc})")
            if seq is None:
                sequences.append({"preset": preset, "index": i, "object": obj, "failed": skipped})
                continue
            gt = seq.gt
            t0 = time.perf_counter()
            result = reconstruct(seq.perception, ReconstructConfig(), hand_model=hand_model)
            t_rec = time.perf_counter() - t0
            rows = evaluate_against_gt(gt, seq.perception.hand, result, hand_model=hand_model,
                                       frame_stride=config.metric_frame_stride)
            entry = {"preset": preset, "index": i, "seed": seed, "object": gt.object_name, "task": gt.task,
                     "frames": gt.num_frames, "grasp_frame_gt": gt.grasp_frame,
                     "grasp_frame_reisom": result.grasp_frame, "visible_frames": int(gt.visible.sum()),
                     "reconstruct_s": t_rec, "rows": rows, "warnings": list(result.warnings), "skipped": skipped}
            log(f"  {preset} #{i} {gt.object_name} ({gt.task}, {gt.num_frames} frames): reconstruct {t_rec:.1f} s, "
                f"MPJPE {rows['input']['mpjpe_mm']:.1f} -> {rows['reisom']['mpjpe_mm']:.1f} mm, "
                f"MRPE {rows['input']['mrpe_mm']:.1f} -> {rows['reisom']['mrpe_mm']:.1f} mm")
            if preset == "dexycb" and i < n_abl:
                abl = []
                for row in ABLATION_ROWS:
                    if not row.optimized:
                        abl.append(rows["input"])
                    elif row == ABLATION_ROWS[-1]:
                        abl.append(rows["reisom"])
                    else:
                        cfg = ReconstructConfig()
                        cfg.interaction.losses = LossTermsConfig(con=row.con, sdf=row.sdf, sm=row.sm, reg=row.reg)
                        cfg.interaction.translation_only = row.translation_only
                        res = reconstruct(seq.perception, cfg, hand_model=hand_model)
                        abl.append(evaluate_against_gt(gt, seq.perception.hand, res, hand_model=hand_model,
                                                       frame_stride=config.metric_frame_stride)["reisom"])
                entry["ablation"] = abl
                log(f"    ablation: MRPE per row {[round(r['mrpe_mm'], 1) for r in abl]}")
            sequences.append(entry)
    done = [s for s in sequences if "rows" in s]
    comparison = {p: {r: _mean_rows([s["rows"][r] for s in done if s["preset"] == p])
                      for r in ("input", "dagger", "reisom")}
                  for p in config.presets if any(s["preset"] == p for s in done)}
    counts = {p: sum(1 for s in done if s["preset"] == p) for p in config.presets}
    abl_entries = [s["ablation"] for s in done if "ablation" in s]
    ablation = [{"row": asdict(row), "metrics": _mean_rows([a[k] for a in abl_entries])}
                for k, row in enumerate(ABLATION_ROWS)] if abl_entries else []
    return {"suite": config.suite, "config": asdict(config), "hand_model": hand_model.name, "counts": counts,
            "ablation_sequences": len(abl_entries), "total_s": time.perf_counter() - t_all,
            "comparison": comparison, "ablation": ablation, "paper": {"comparison": PAPER_COMPARISON,
                                                                        "ablation": list(PAPER_ABLATION)},
            "sequences": sequences}


def _cell(ours: float | None, paper: float | None) -> str:
    o = "-" if ours is None or math.isnan(ours) else f"{ours:.2f}"
    p = "-" if paper is None else f"{paper:.2f}"
    return f"{o} ({p})"


_LABELS = {"input": "HaPTIC-like input", "dagger": "input, GT wrist (HaPTIC†)", "reisom": "reisom"}
_HEAD = "MPJPE ↓ | MRPE ↓ | IV-mean ↓ | IV-max ↓ | ID-mean ↓ | ID-max ↓ | JM ↓"


def tables_markdown(results: dict) -> str:
    """The comparison and ablation tables, each cell 'ours (paper)'."""
    overridden = results["config"].get("sequences") is not None
    suite = f"{results['suite']} suite" + (" with overridden counts" if overridden else "")
    lines = [f"# Accuracy benchmark ({suite}, synthetic ground truth, hand model {results['hand_model']})", "",
             "Each cell: ours (the paper's value). Units: MPJPE mm, MRPE mm, IV cm³, ID mm, JM in 10 m/s³ "
             "(reisom_core.metrics). Sequences per preset: "
             + ", ".join(f"{p} {n}" for p, n in results["counts"].items()) + ".", "",
             "## Comparison (paper Table 2)", "", f"| Dataset | Method | {_HEAD} |", "|---|---|" + "---|" * 7]
    for preset, rows in results["comparison"].items():
        for key, vals in rows.items():
            paper = PAPER_COMPARISON.get(preset, {}).get(key, {})
            cells = " | ".join(_cell(vals[m], paper.get(m)) for m in METRIC_KEYS)
            lines.append(f"| {preset} (synthetic) | {_LABELS[key]} | {cells} |")
    if results["ablation"]:
        lines += ["", f"## Ablation on dexycb (paper Table 1), {results['ablation_sequences']} sequences", "",
                  f"| L_con | L_sdf | L_reg | L_sm | {_HEAD} |", "|---|---|---|---|" + "---|" * 7]
        for k, entry in enumerate(results["ablation"]):
            row = entry["row"]
            flags = " | ".join("✓" if row[n] else "×" for n in ("con", "sdf", "reg", "sm"))
            if row["translation_only"]:
                flags = flags.replace("✓", "✓ (transl.)", 1)
            cells = " | ".join(_cell(entry["metrics"][m], PAPER_ABLATION[k].get(m)) for m in METRIC_KEYS)
            lines.append(f"| {flags} | {cells} |")
    return "\n".join(lines) + "\n"


def write_outputs(out_dir: str | Path, results: dict) -> tuple[Path, Path]:
    """DIR/results.json and DIR/tables.md, atomically."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    return atomic_write_json(out / "results.json", json_safe(results)), atomic_write_text(out / "tables.md",
                                                                                 tables_markdown(results))
