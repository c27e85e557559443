"""The paper's accuracy benchmark on synthetic ground truth: for each preset (dexycb, hoi4d) generate sequences,
run ``reisom_core.optim.reconstruct`` in-process on their simulated perception under both hand-error profiles
(``paper``: calibrated to the paper's HaPTIC rows, ``mild``: a good estimator; the same scenes), score the
HaPTIC-like input, the input with the ground-truth wrist (dagger) and the reconstruction, and report their
distributions (mean, median, p90), the fraction of sequences the optimizer made worse than their input, the
issue-13 targets met or missed, an error budget (oracle inputs swapped in one at a time, ``oracles``) and Table
1's loss ablation on dexycb. Writes ``results.json`` (every sequence's rows) and ``tables.md``.

Input vs reisom: the reconstruction is scored twice (reisom_core.evaluation): ``reisom``, the paper's row (every
visible frame, MRPE aligned at the first visible frame), and ``reisom_common``, on the input's own frames (visible
and estimated) with MRPE aligned at the input's first estimate. Whether reisom made its input worse (the
worse-than-input counts, the MRPE ratios and the issue-13 MRPE target) is decided on ``reisom_common``: the input
row is undefined on the frames its estimator missed, and the paper's row, aligned at a frame the motion prior may
have filled, is a different quantity. The paper's row and its ratio are reported beside it.

Seeds: sequence i of a preset uses seed ``seed_base + i`` (hoi4d: ``seed_base + 500_000 + i``); ``seed_base`` is
drawn fresh from SEED_RANGE for every run unless given (it is printed and recorded, so a run can be repeated),
so no constant is tuned to named seeds. The object of a seed is drawn from the whole YCB set by that seed; a
seed whose object cannot be grasped (no verified grasp found) is replaced by seed + 100_000 k, recorded.
Ablation rows follow Table 1 (L_con, L_sdf, L_reg, L_sm; row 1 = the unoptimized input, row 2 = contact only with
translation-only optimization); the toggles act on the interaction stage, the grasping stage keeps its defaults.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from reisom_core.errors import ConfigError, InputError
from reisom_core.evaluation import evaluate_against_gt, json_safe
from reisom_core.io.atomic import atomic_write_json, atomic_write_text
from reisom_core.metrics import METRIC_KEYS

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

SEED_RANGE = (1_000_000, 1_000_000_000)  # the bench's seeds; tests and docs use seeds below 1_000_000
HOI4D_SEED_OFFSET = 500_000
PROFILES = ("paper", "mild")  # hand-error profile variants: "paper" = preset "dexycb", "mild" = "dexycb-mild"


@dataclass(frozen=True)
class SuiteSpec:
    """Counts and sizes of a suite."""

    sequences: int  # per preset
    ablation_sequences: int  # dexycb sequences that also run Table 1's rows
    budget_sequences: int  # per preset, paper profile: sequences that also run the error budget's oracles
    width: int
    height: int


SUITES = {
    "quick": SuiteSpec(2, 2, 0, 320, 240),
    "standard": SuiteSpec(24, 0, 6, 160, 120),
    "full": SuiteSpec(120, 120, 24, 320, 240),
}

# the issue-13 targets on the paper-calibrated profiles (ratios of means) and the mild profiles (counts)
TARGET_MRPE_RATIO = {"dexycb": 0.35, "hoi4d": 0.5}
TARGET_IV_MEAN_CM3 = 0.14
TARGET_ID_MEAN_MM = 5.0
MILD_MRPE_WORSE_RATIO = 1.1
MILD_MRPE_WORSE_FRACTION = 1 / 20
WORSE_MRPE_RATIO = 1.05  # "worse than the input": MRPE > 1.05x, IV > the GT-wrist input, MPJPE > input + 0.5 mm,
# JM > 1.001x
WORSE_MPJPE_MM = 0.5
# JM counts as worse above the input's by more than the float32 hand model's round-off: a sequence the optimizer
# returns unchanged (no grasp, or the acceptance's fallback to the input) scores its input's JM to about 1e-5
# relative, and a strict ">" flagged half of those as worse
WORSE_JM_RATIO = 1.001
SCORED_ROWS = ("input", "dagger", "reisom", "reisom_common")  # see the module docstring for reisom_common


@dataclass
class AccuracyConfig:
    """What the benchmark runs; ``suite`` sets the counts and the image size (see SUITES); None = the suite's."""

    suite: str = "quick"
    presets: tuple[str, ...] = ("dexycb", "hoi4d")
    profiles: tuple[str, ...] = PROFILES
    sequences: int | None = None
    ablation_sequences: int | None = None
    budget_sequences: int | None = None
    seed_base: int | None = None  # None: drawn from SEED_RANGE
    frames: int | None = None  # shorten every sequence to this many frames (None: the preset's)
    width: int | None = None
    height: int | None = None
    max_seed_retries: int = 5
    metric_frame_stride: int = 1
    num_threads: int = 1
    jobs: int = 1  # worker processes (one sequence each at a time)


def _finite(values) -> np.ndarray:
    arr = np.asarray([v for v in values if v is not None and not math.isnan(v)], dtype=np.float64)
    return arr


def _nanmean(values: list[float]) -> float:
    arr = _finite(values)
    return float(arr.mean()) if len(arr) else float("nan")


def _mean_rows(rows: list[dict[str, float]]) -> dict[str, float]:
    return {m: _nanmean([r[m] for r in rows]) for m in METRIC_KEYS}


def distribution(values) -> dict[str, float]:
    """mean, median, p90 and max of the finite values (NaN when none)."""
    arr = _finite(values)
    if not len(arr):
        return {k: float("nan") for k in ("mean", "median", "p90", "max")}
    return {"mean": float(arr.mean()), "median": float(np.median(arr)), "p90": float(np.percentile(arr, 90)),
            "max": float(arr.max())}


def worse_than_input(rows: dict[str, dict[str, float]]) -> dict[str, bool]:
    """Per sequence: where the reconstruction is worse than its input (see WORSE_*; IV against the GT-wrist
    input, as the input's own IV is undefined without a wrist), on the input's frames (``reisom_common``)."""
    i, d, r = rows["input"], rows["dagger"], rows["reisom_common"]
    return {"mrpe": bool(r["mrpe_mm"] > WORSE_MRPE_RATIO * i["mrpe_mm"]),
            "mrpe_1.1": bool(r["mrpe_mm"] > MILD_MRPE_WORSE_RATIO * i["mrpe_mm"]),
            "iv": bool(r["iv_mean_cm3"] > d["iv_mean_cm3"]),
            "mpjpe": bool(r["mpjpe_mm"] > i["mpjpe_mm"] + WORSE_MPJPE_MM),
            "jm": bool(r["jm"] > WORSE_JM_RATIO * i["jm"])}


def variant_name(preset: str, profile: str) -> str:
    """The synth preset of (dexycb|hoi4d, paper|mild): dexycb, dexycb-mild, ..."""
    return preset if profile == "paper" else f"{preset}-{profile}"


def summarize(entries: list[dict]) -> dict:
    """Distributions, worse-than-input fractions and gate decisions over one variant's sequences."""
    done = [e for e in entries if "rows" in e]
    out: dict = {"sequences": len(done)}
    if not done:
        return out
    dist = {}
    for row in SCORED_ROWS:
        dist[row] = {m: distribution([e["rows"][row][m] for e in done]) for m in METRIC_KEYS}
    out["distribution"] = dist
    # on the input's frames (the comparison) and, beside it, the paper's row over the input's
    out["mrpe_ratio_of_means"] = dist["reisom_common"]["mrpe_mm"]["mean"] / dist["input"]["mrpe_mm"]["mean"]
    out["mrpe_ratio_per_sequence"] = distribution([e["rows"]["reisom_common"]["mrpe_mm"]
                                                   / e["rows"]["input"]["mrpe_mm"] for e in done])
    out["mrpe_ratio_of_means_all_visible"] = dist["reisom"]["mrpe_mm"]["mean"] / dist["input"]["mrpe_mm"]["mean"]
    out["mrpe_ratio_per_sequence_all_visible"] = distribution([e["rows"]["reisom"]["mrpe_mm"]
                                                               / e["rows"]["input"]["mrpe_mm"] for e in done])
    flags = [worse_than_input(e["rows"]) for e in done]
    out["worse_fraction"] = {k: float(np.mean([f[k] for f in flags])) for k in flags[0]}
    out["worse_count"] = {k: int(np.sum([f[k] for f in flags])) for k in flags[0]}
    decisions: dict[str, int] = {}
    for e in done:
        k = e.get("evidence_gate", {}).get("decision", "no grasp")
        decisions[k] = decisions.get(k, 0) + 1
    out["gate_decisions"] = decisions
    accept: dict[str, int] = {}
    for e in done:
        for stage, d in e.get("evidence_gate", {}).get("stages", {}).items():
            k = f"{stage} {d.get('decision', '?')}"
            accept[k] = accept.get(k, 0) + 1
    out["acceptance_decisions"] = accept
    return out


def _stage_cell(gate: dict) -> str:
    """'i opt / g 0.50' style: each stage's acceptance (opt = optimized kept, a number = the fraction kept)."""
    parts = []
    for stage, d in gate.get("stages", {}).items():
        a = d.get("alpha", 1.0)
        parts.append(f"{stage[0]} {'opt' if a >= 1.0 else format(a, '.2f')}")
    return " / ".join(parts) or "-"


def targets(summary: dict) -> list[dict]:
    """The issue-13 targets, each {name, value, threshold, met}."""
    rows: list[dict] = []
    for variant, s in summary.items():
        if not s.get("sequences"):
            continue
        base, _, prof = variant.partition("-")
        dist = s["distribution"]
        if not prof:
            rows.append({"name": f"{variant}: MRPE reisom / input (means, the input's frames)",
                         "value": s["mrpe_ratio_of_means"],
                         "threshold": f"<= {TARGET_MRPE_RATIO[base]}",
                         "met": s["mrpe_ratio_of_means"] <= TARGET_MRPE_RATIO[base]})
            for name, m, thr in (("IV-mean cm3", "iv_mean_cm3", TARGET_IV_MEAN_CM3),
                                 ("ID-mean mm", "id_mean_mm", TARGET_ID_MEAN_MM)):
                v = dist["reisom_common"][m]["mean"]
                rows.append({"name": f"{variant}: {name}", "value": v, "threshold": f"<= {thr}", "met": v <= thr})
            for name, m in (("MPJPE mm", "mpjpe_mm"), ("JM", "jm")):
                v, ref = dist["reisom_common"][m]["mean"], dist["input"][m]["mean"]
                rows.append({"name": f"{variant}: {name} reisom vs input (means)", "value": v,
                             "threshold": f"<= {ref:.2f}", "met": v <= ref})
        else:
            f = s["worse_fraction"]["mrpe_1.1"]
            rows.append({"name": f"{variant}: fraction with MRPE > {MILD_MRPE_WORSE_RATIO}x input", "value": f,
                         "threshold": f"<= {MILD_MRPE_WORSE_FRACTION:.2f}", "met": f <= MILD_MRPE_WORSE_FRACTION})
            n = s["worse_count"]["iv"]
            rows.append({"name": f"{variant}: sequences with IV above the GT-wrist input", "value": float(n),
                         "threshold": "0", "met": n == 0})
    return rows


def _generate(preset: str, i: int, seed0: int, config: AccuracyConfig, spec: SuiteSpec, hand_model, log):
    from reisom_core.synth import SynthConfig, generate_sequence
    from reisom_core.synth.objects import ycb_names

    names = ycb_names()
    skipped = []
    for retry in range(config.max_seed_retries):
        s = seed0 + 100_000 * retry
        obj = "ycb:" + names[int(np.random.default_rng(s).integers(len(names)))]
        try:
            seq = generate_sequence(SynthConfig(object=obj, seed=s, profile=preset, frames=config.frames,
                                                width=config.width or spec.width, height=config.height or spec.height),
                                    hand_model=hand_model)
            return seq, s, skipped
        except InputError as exc:
            skipped.append({"seed": s, "object": obj, "reason": str(exc)})
            log(f"  {preset} #{i} {obj} seed {s}: skipped ({exc})")
    return None, seed0, skipped


_WORKER: dict = {}


def _hand_model():
    from reisom_core.hand import load_hand_model

    if "hand" not in _WORKER:
        _WORKER["hand"] = load_hand_model("right")
    return _WORKER["hand"]


def _sequence_entries(task: tuple) -> tuple[list[dict], list[str]]:
    """One (preset, index) of the suite: generate, reconstruct under each profile, the budget and the ablation.
    Returns (entries, log lines); runs in a worker process with ``jobs`` > 1."""
    import torch

    from reisom_core.optim.config import LossTermsConfig, ReconstructConfig
    from reisom_core.optim.reconstruct import reconstruct
    from reisom_core.synth.sequence import with_hand_profile

    from .oracles import ORACLES, oracle_input

    preset, i, config, spec, seed_base, n_bud, n_abl = task
    if config.num_threads > 0:
        torch.set_num_threads(config.num_threads)
    hand_model = _hand_model()
    lines: list[str] = []
    log = lines.append
    entries: list[dict] = []

    def score(seq, result):
        return evaluate_against_gt(seq.gt, seq.perception.hand, result, hand_model=hand_model,
                                   frame_stride=config.metric_frame_stride)

    seed0 = seed_base + (HOI4D_SEED_OFFSET if preset == "hoi4d" else 0) + i
    base_seq, seed, skipped = _generate(preset, i, seed0, config, spec, hand_model, log)
    if base_seq is None:
        return [{"preset": preset, "index": i, "failed": skipped}], lines
    for profile in config.profiles:
        variant = variant_name(preset, profile)
        seq = base_seq if profile == "paper" else with_hand_profile(base_seq, variant, hand_model)
        gt = seq.gt
        t0 = time.perf_counter()
        result = reconstruct(seq.perception, ReconstructConfig(), hand_model=hand_model)
        t_rec = time.perf_counter() - t0
        rows = score(seq, result)
        entry = {"preset": preset, "profile": profile, "variant": variant, "index": i, "seed": seed,
                 "object": gt.object_name, "task": gt.task, "frames": gt.num_frames,
                 "grasp_frame_gt": gt.grasp_frame, "grasp_frame_reisom": result.grasp_frame,
                 "visible_frames": int(gt.visible.sum()), "reconstruct_s": t_rec, "rows": rows,
                 "evidence_gate": dict(result.evidence_gate), "camera_track": dict(result.camera_track),
                 "losses": dict(result.losses), "warnings": list(result.warnings), "skipped": skipped}
        log(f"  {variant} #{i} seed {seed} {gt.object_name} ({gt.task}, {gt.num_frames} frames): "
            f"{t_rec:.1f} s, MRPE {rows['input']['mrpe_mm']:.1f} -> {rows['reisom_common']['mrpe_mm']:.1f} mm "
            f"(all visible {rows['reisom']['mrpe_mm']:.1f}), "
            f"IV {rows['dagger']['iv_mean_cm3']:.2f} -> {rows['reisom']['iv_mean_cm3']:.2f}, "
            f"gate {result.evidence_gate.get('decision', '-')} w={result.evidence_gate.get('weight', 1):.2f}, "
            f"camera {result.camera_track.get('action', '-')}")
        if profile == "paper" and i < n_bud:
            budget = {}
            for oracle in ORACLES:
                per, contact_oracle = oracle_input(seq, oracle, hand_model)
                res_o = reconstruct(per, ReconstructConfig(), hand_model=hand_model, contact_oracle=contact_oracle)
                budget[oracle] = evaluate_against_gt(gt, per.hand, res_o, hand_model=hand_model,
                                                     frame_stride=config.metric_frame_stride)
            entry["budget"] = budget
            log("    budget MRPE: " + ", ".join(f"{k} {v['reisom']['mrpe_mm']:.1f}" for k, v in budget.items()))
        if preset == "dexycb" and profile == "paper" and i < n_abl:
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
                    abl.append(score(seq, reconstruct(seq.perception, cfg, hand_model=hand_model))["reisom"])
            entry["ablation"] = abl
            log(f"    ablation: MRPE per row {[round(r['mrpe_mm'], 1) for r in abl]}")
        entries.append(entry)
    return entries, lines


def run_accuracy(config: AccuracyConfig, log: Callable[[str], None] = print,
                 on_progress: Callable[[dict], None] | None = None) -> dict:
    """Run the benchmark; returns the results.json document (see the module docstring). With ``jobs`` > 1 the
    sequences run in that many worker processes (results in suite order). ``on_progress(results)`` is called
    after every finished scene with the document of the scenes done so far (``partial`` true; what the CLI
    writes as it goes, so an interrupted run still leaves its per-sequence rows and tables)."""
    if config.suite not in SUITES:
        raise ConfigError(f"accuracy suite must be one of {sorted(SUITES)}, got {config.suite!r}")
    for p in config.profiles:
        if p not in PROFILES:
            raise ConfigError(f"accuracy profile must be one of {PROFILES}, got {p!r}")
    for p in config.presets:
        if p not in ("dexycb", "hoi4d"):
            raise ConfigError(f"unknown preset {p!r}; expected dexycb or hoi4d")
    if config.jobs < 1:
        raise ConfigError(f"accuracy jobs must be >= 1, got {config.jobs}")
    spec = SUITES[config.suite]
    n_seq = config.sequences if config.sequences is not None else spec.sequences
    n_abl = min(config.ablation_sequences if config.ablation_sequences is not None else spec.ablation_sequences,
                n_seq)
    n_bud = min(config.budget_sequences if config.budget_sequences is not None else spec.budget_sequences, n_seq)
    seed_base = config.seed_base if config.seed_base is not None else int(
        np.random.default_rng().integers(SEED_RANGE[0], SEED_RANGE[1] - HOI4D_SEED_OFFSET - 1_000_000))
    log(f"seed base {seed_base} (rerun with --seed-base {seed_base} to repeat)")
    hand_name = _hand_model().name
    log(f"hand model: {hand_name}")
    t_all = time.perf_counter()
    # presets interleaved (scene i of every preset before scene i + 1), so a run stopped early covers them all
    tasks = [(p, i, config, spec, seed_base, n_bud, n_abl) for i in range(n_seq) for p in config.presets]
    finished: dict[int, list[dict]] = {}

    def collect(k: int, entries: list[dict], lines: list[str]) -> None:
        for line in lines:
            log(line)
        finished[k] = entries
        if on_progress is not None:
            on_progress(assemble_results(config, spec, seed_base, hand_name, [e for j in sorted(finished)
                                                                              for e in finished[j]],
                                         time.perf_counter() - t_all, partial=len(finished) < len(tasks)))

    if config.jobs == 1:
        for k, t in enumerate(tasks):
            collect(k, *_sequence_entries(t))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(config.jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(_sequence_entries, t): k for k, t in enumerate(tasks)}
            for fut in as_completed(futures):
                collect(futures[fut], *fut.result())
    sequences = [e for k in sorted(finished) for e in finished[k]]
    return assemble_results(config, spec, seed_base, hand_name, sequences, time.perf_counter() - t_all)


def assemble_results(config: AccuracyConfig, spec: SuiteSpec, seed_base: int, hand_name: str,
                     sequences: list[dict], total_s: float, partial: bool = False) -> dict:
    """The results.json document from the per-sequence entries (all of the suite, or those done so far)."""
    from .oracles import ORACLES

    done = [s for s in sequences if "rows" in s]
    variants = [variant_name(p, q) for p in config.presets for q in config.profiles]
    comparison = {v: {r: _mean_rows([s["rows"][r] for s in done if s["variant"] == v])
                      for r in SCORED_ROWS}
                  for v in variants if any(s["variant"] == v for s in done)}
    summary = {v: summarize([s for s in done if s["variant"] == v]) for v in variants}
    budget_entries = [s for s in done if "budget" in s]
    budget = {}
    for p in config.presets:
        es = [s for s in budget_entries if s["preset"] == p]
        if es:
            budget[p] = {"sequences": len(es), "input": _mean_rows([s["rows"]["input"] for s in es]),
                         "reisom": _mean_rows([s["rows"]["reisom"] for s in es]),
                         **{o: _mean_rows([s["budget"][o]["reisom"] for s in es]) for o in ORACLES}}
    counts = {v: sum(1 for s in done if s["variant"] == v) for v in variants}
    abl_entries = [s["ablation"] for s in done if "ablation" in s]
    ablation = [{"row": asdict(row), "metrics": _mean_rows([a[k] for a in abl_entries])}
                for k, row in enumerate(ABLATION_ROWS)] if abl_entries else []
    cfg = asdict(config)
    cfg["seed_base"] = seed_base
    cfg["width"], cfg["height"] = config.width or spec.width, config.height or spec.height
    return {"suite": config.suite, "config": cfg, "hand_model": hand_name, "counts": counts, "partial": partial,
            "seed_base": seed_base, "ablation_sequences": len(abl_entries), "total_s": total_s,
            "comparison": comparison, "summary": summary, "targets": targets(summary), "budget": budget,
            "ablation": ablation, "paper": {"comparison": PAPER_COMPARISON, "ablation": list(PAPER_ABLATION)},
            "sequences": sequences}


def _cell(ours: float | None, paper: float | None) -> str:
    o = "-" if ours is None or math.isnan(ours) else f"{ours:.2f}"
    p = "-" if paper is None else f"{paper:.2f}"
    return f"{o} ({p})"


_LABELS = {"input": "HaPTIC-like input", "dagger": "input, GT wrist (HaPTIC†)", "reisom": "reisom",
           "reisom_common": "reisom, on the input's frames"}
_HEAD = "MPJPE ↓ | MRPE ↓ | IV-mean ↓ | IV-max ↓ | ID-mean ↓ | ID-max ↓ | JM ↓"


def _f(v: float | None, fmt: str = ".2f") -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def tables_markdown(results: dict) -> str:
    """The comparison, distribution, worse-than-input, targets, error budget, ablation and per-sequence tables."""
    cfg = results["config"]
    overridden = cfg.get("sequences") is not None
    suite = f"{results['suite']} suite" + (" with overridden counts" if overridden else "")
    frames = f"{cfg['frames']} frames per sequence" if cfg.get("frames") else "the presets' sequence lengths"
    lines = [f"# Accuracy benchmark ({suite}, synthetic ground truth, hand model {results['hand_model']})", "",
             f"Seed base {results['seed_base']} (dexycb seeds base + i, hoi4d base + {HOI4D_SEED_OFFSET} + i; objects "
             f"drawn from the whole YCB set by the seed), images {cfg['width']}x{cfg['height']}, {frames}, "
             f"{results['total_s'] / 60:.1f} min" + (" (PARTIAL: the scenes finished so far)"
                                                      if results.get("partial") else "") + ". Sequences per variant: "
             + ", ".join(f"{p} {n}" for p, n in results["counts"].items()) + ". Variants: dexycb / hoi4d = the "
             "paper-calibrated hand errors, -mild = the same scenes with milder hand errors.", "",
             "Units: MPJPE mm, MRPE mm, IV cm³, ID mm, JM in 10 m/s³ (reisom_core.metrics).", "",
             "## Comparison (paper Table 2): means, each cell ours (the paper's value)", "",
             f"| Variant | Method | {_HEAD} |", "|---|---|" + "---|" * 7]
    for variant, rows in results["comparison"].items():
        base = variant.partition("-")[0]
        for key, vals in rows.items():
            paper = PAPER_COMPARISON.get(base, {}).get(key, {}) if "-" not in variant else {}
            cells = " | ".join(_cell(vals[m], paper.get(m)) for m in METRIC_KEYS)
            lines.append(f"| {variant} | {_LABELS[key]} | {cells} |")
    summary = results.get("summary", {})
    if summary:
        lines += ["", "## Distributions over sequences (mean / median / p90)", "",
                  "reisom on the input's frames (MRPE aligned at the input's first estimate) except MRPE all visible "
                  "(the paper's row, aligned at the first visible frame) and its ratio.", "",
                  "| Variant | MRPE input | MRPE reisom | MRPE ratio (of means; per-seq median) | MRPE reisom all visible "
                  "| ratio all visible | IV GT-wrist input | IV reisom | ID reisom | MPJPE input → reisom | "
                  "JM input → reisom |", "|---|" + "---|" * 10]
        for variant, s in summary.items():
            if not s.get("sequences"):
                continue
            d = s["distribution"]

            def mmp(row, m):
                x = d[row][m]
                return f"{_f(x['mean'])} / {_f(x['median'])} / {_f(x['p90'])}"
            lines.append(f"| {variant} | {mmp('input', 'mrpe_mm')} | {mmp('reisom_common', 'mrpe_mm')} | "
                         f"x{_f(s['mrpe_ratio_of_means'])}; x{_f(s['mrpe_ratio_per_sequence']['median'])} | "
                         f"{mmp('reisom', 'mrpe_mm')} | x{_f(s['mrpe_ratio_of_means_all_visible'])}; "
                         f"x{_f(s['mrpe_ratio_per_sequence_all_visible']['median'])} | "
                         f"{mmp('dagger', 'iv_mean_cm3')} | {mmp('reisom_common', 'iv_mean_cm3')} | "
                         f"{mmp('reisom_common', 'id_mean_mm')} | {_f(d['input']['mpjpe_mm']['mean'])} → "
                         f"{_f(d['reisom_common']['mpjpe_mm']['mean'])} | {_f(d['input']['jm']['mean'])} → "
                         f"{_f(d['reisom_common']['jm']['mean'])} |")
        lines += ["", "## Sequences worse than their input", "",
                  "reisom on the input's frames: "
                  f"MRPE > {WORSE_MRPE_RATIO}x input (and > {MILD_MRPE_WORSE_RATIO}x); IV > the GT-wrist input's; "
                  f"MPJPE > input + {WORSE_MPJPE_MM} mm; JM > {WORSE_JM_RATIO}x input. Evidence-gate decisions and "
                  "per-stage acceptance "
                  "(optimized kept / blended toward the input / the input) per variant.", "",
                  "| Variant | n | MRPE >1.05x | MRPE >1.1x | IV | MPJPE | JM | gate decisions | acceptance |",
                  "|---|" + "---|" * 8]
        for variant, s in summary.items():
            if not s.get("sequences"):
                continue
            c, n = s["worse_count"], s["sequences"]
            gd = ", ".join(f"{k} {v}" for k, v in sorted(s["gate_decisions"].items()))
            ad = ", ".join(f"{k} {v}" for k, v in sorted(s.get("acceptance_decisions", {}).items())) or "-"
            lines.append(f"| {variant} | {n} | {c['mrpe']} | {c['mrpe_1.1']} | {c['iv']} | {c['mpjpe']} | {c['jm']} | "
                         f"{gd} | {ad} |")
    if results.get("targets"):
        lines += ["", "## Issue-13 targets", "", "| Target | Value | Threshold | Met |", "|---|---|---|---|"]
        for t in results["targets"]:
            lines.append(f"| {t['name']} | {_f(t['value'], '.3f')} | {t['threshold']} | {'yes' if t['met'] else 'NO'} |")
    if results.get("budget"):
        lines += ["", "## Error budget (paper profile; reisom with one input replaced by its ground truth)", "",
                  "| Preset | n | Run | MPJPE | MRPE | IV-mean | ID-mean | JM |", "|---|---|---|---|---|---|---|---|"]
        for p, b in results["budget"].items():
            for run in [k for k in b if k != "sequences"]:
                v = b[run]
                lines.append(f"| {p} | {b['sequences']} | {run} | {_f(v['mpjpe_mm'])} | {_f(v['mrpe_mm'])} | "
                             f"{_f(v['iv_mean_cm3'])} | {_f(v['id_mean_mm'])} | {_f(v['jm'])} |")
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
    seqs = [s for s in results["sequences"] if "rows" in s]
    if seqs:
        lines += ["", "## Per sequence", "",
                  "out = reisom on the input's frames; all vis. = the paper's row (every visible frame).", "",
                  "| Variant | Seed | Object | Task | MRPE in → out (ratio) | MRPE all vis. (ratio) | "
                  "IV GT-wrist in → out | MPJPE in → out | JM in → out | Gate (w) | Accepted (i/g) |",
                  "|---|" + "---|" * 10]
        for s in seqs:
            r = s["rows"]
            rc = r["reisom_common"]
            g = s.get("evidence_gate", {})
            ratio = rc["mrpe_mm"] / r["input"]["mrpe_mm"] if r["input"]["mrpe_mm"] else float("nan")
            ratio_all = r["reisom"]["mrpe_mm"] / r["input"]["mrpe_mm"] if r["input"]["mrpe_mm"] else float("nan")
            lines.append(f"| {s['variant']} | {s['seed']} | {s['object'].replace('ycb:', '')} | {s['task']} | "
                         f"{_f(r['input']['mrpe_mm'], '.1f')} → {_f(rc['mrpe_mm'], '.1f')} (x{_f(ratio)}) | "
                         f"{_f(r['reisom']['mrpe_mm'], '.1f')} (x{_f(ratio_all)}) | "
                         f"{_f(r['dagger']['iv_mean_cm3'])} → {_f(rc['iv_mean_cm3'])} | "
                         f"{_f(r['input']['mpjpe_mm'], '.1f')} → {_f(rc['mpjpe_mm'], '.1f')} | "
                         f"{_f(r['input']['jm'])} → {_f(rc['jm'])} | "
                         f"{g.get('decision', '-')} ({_f(g.get('weight'))}) | {_stage_cell(g)} |")
    return "\n".join(lines) + "\n"


def write_outputs(out_dir: str | Path, results: dict) -> tuple[Path, Path]:
    """DIR/results.json and DIR/tables.md, atomically."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return atomic_write_json(out / "results.json", json_safe(results)), atomic_write_text(out / "tables.md",
                                                                                 tables_markdown(results))
