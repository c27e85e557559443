"""The accuracy bench's statistics and tables on hand-made rows (no sequences generated)."""

import math

from reisom_core.bench.accuracy import (SEED_RANGE, SUITES, AccuracyConfig, assemble_results, distribution,
                                        summarize, tables_markdown, targets, variant_name, worse_than_input)
from reisom_core.metrics import METRIC_KEYS


def _rows(mrpe_in, mrpe_out, iv_dagger, iv_out, mpjpe_in=8.0, mpjpe_out=8.0, jm_in=1.0, jm_out=0.9,
          mrpe_all_visible=None):
    """Rows with reisom_common (the input's frames) = the given figures; the paper's row (all visible frames)
    differs only in MRPE, ``mrpe_all_visible`` (default: the same)."""
    base = {m: float("nan") for m in METRIC_KEYS}
    common = {**base, "mpjpe_mm": mpjpe_out, "mrpe_mm": mrpe_out, "iv_mean_cm3": iv_out, "id_mean_mm": 1.0,
              "jm": jm_out}
    return {"input": {**base, "mpjpe_mm": mpjpe_in, "mrpe_mm": mrpe_in, "jm": jm_in},
            "dagger": {**base, "mpjpe_mm": mpjpe_in, "iv_mean_cm3": iv_dagger, "id_mean_mm": 5.0, "jm": jm_in},
            "reisom": {**common, "mrpe_mm": mrpe_out if mrpe_all_visible is None else mrpe_all_visible},
            "reisom_common": common}


def _entry(variant, seed, rows, decision="contacts", grasping_alpha=1.0):
    stages = {"interaction": {"decision": "optimized", "alpha": 1.0},
              "grasping": {"decision": "optimized" if grasping_alpha >= 1 else "blended", "alpha": grasping_alpha}}
    return {"variant": variant, "preset": variant.split("-")[0], "seed": seed, "object": "ycb:025_mug",
            "task": "lift", "rows": rows, "evidence_gate": {"decision": decision, "weight": 1.0, "stages": stages}}


def test_distribution_and_worse_flags():
    d = distribution([1.0, 2.0, 3.0, float("nan"), 10.0])
    assert d["mean"] == 4.0 and d["median"] == 2.5 and d["max"] == 10.0 and 7.0 < d["p90"] < 10.0
    assert math.isnan(distribution([])["mean"])
    w = worse_than_input(_rows(100.0, 106.0, 0.5, 0.6, mpjpe_out=8.6))
    assert w == {"mrpe": True, "mrpe_1.1": False, "iv": True, "mpjpe": True, "jm": False}
    # decided on the input's frames: a filled first visible frame (the paper's row) does not flag it, nor hide it
    assert not worse_than_input(_rows(100.0, 90.0, 0.5, 0.4, mrpe_all_visible=300.0))["mrpe"]
    assert worse_than_input(_rows(100.0, 120.0, 0.5, 0.4, mrpe_all_visible=50.0))["mrpe"]
    # JM: an unchanged result's round-off is not worse, one per cent more is
    assert not worse_than_input(_rows(100.0, 90.0, 0.5, 0.4, jm_in=0.667222, jm_out=0.667225))["jm"]
    assert worse_than_input(_rows(100.0, 90.0, 0.5, 0.4, jm_in=1.0, jm_out=1.01))["jm"]
    assert variant_name("hoi4d", "mild") == "hoi4d-mild" and variant_name("dexycb", "paper") == "dexycb"
    assert SUITES["standard"].sequences >= 24 and SEED_RANGE[0] >= 1_000_000


def test_summary_targets_and_tables():
    entries = [_entry("dexycb", 1_000_000 + i, _rows(150.0, 30.0 + i, 1.0, 0.1, mrpe_all_visible=60.0 + i))
               for i in range(4)]
    entries += [_entry("dexycb-mild", 1_000_000 + i, _rows(40.0, 30.0 if i else 50.0, 0.3, 0.05), "partial",
                       0.5 if i == 0 else 1.0) for i in range(4)]
    summary = {v: summarize([e for e in entries if e["variant"] == v]) for v in ("dexycb", "dexycb-mild")}
    s = summary["dexycb"]
    assert s["sequences"] == 4 and abs(s["mrpe_ratio_of_means"] - 31.5 / 150.0) < 1e-9
    assert abs(s["mrpe_ratio_of_means_all_visible"] - 61.5 / 150.0) < 1e-9
    assert s["worse_count"]["mrpe"] == 0 and s["gate_decisions"] == {"contacts": 4}
    assert summary["dexycb-mild"]["worse_count"]["mrpe_1.1"] == 1
    assert summary["dexycb-mild"]["acceptance_decisions"] == {"interaction optimized": 4, "grasping blended": 1,
                                                              "grasping optimized": 3}
    t = {r["name"]: r for r in targets(summary)}
    assert t["dexycb: MRPE reisom / input (means, the input's frames)"]["met"]
    assert t["dexycb: IV-mean cm3"]["met"] and t["dexycb: JM reisom vs input (means)"]["met"]
    assert not t["dexycb-mild: fraction with MRPE > 1.1x input"]["met"]  # 1 in 4 > 1 in 20
    assert t["dexycb-mild: sequences with IV above the GT-wrist input"]["met"]
    results = {"suite": "standard", "config": {"sequences": None, "frames": None, "width": 160, "height": 120},
               "hand_model": "open", "seed_base": 1_000_000, "total_s": 60.0,
               "counts": {"dexycb": 4, "dexycb-mild": 4}, "comparison": {}, "summary": summary,
               "targets": targets(summary), "budget": {}, "ablation": [], "ablation_sequences": 0,
               "sequences": entries}
    md = tables_markdown(results)
    assert "Seed base 1000000" in md and "## Issue-13 targets" in md and "| NO |" in md
    assert md.count("| dexycb-mild | 100000") == 4  # per-sequence rows
    assert "| i opt / g 0.50 |" in md and "grasping blended 1" in md and "PARTIAL" not in md


def test_partial_results_are_marked_and_tabled():
    """What the CLI writes after each finished scene: the document of the scenes done so far, marked partial."""
    entries = [_entry("dexycb", 1_000_000 + i, _rows(150.0, 30.0 + i, 1.0, 0.1)) for i in range(2)]
    config = AccuracyConfig(suite="standard", presets=("dexycb",), profiles=("paper",))
    res = assemble_results(config, SUITES["standard"], 1_000_000, "open", entries, 12.0, partial=True)
    assert res["partial"] and res["counts"] == {"dexycb": 2} and len(res["sequences"]) == 2
    md = tables_markdown(res)
    assert "PARTIAL" in md and md.count("| dexycb | 100000") == 2
