"""Calibrate the synthetic hand estimator's depth errors to the paper's HaPTIC input rows (docs/synth-calibration.md).

    python tools/calibrate_hand_profiles.py --cache DIR [--sequences 16] [--seed-base 900000]

1. Generates (once, cached in DIR) ``--sequences`` ground-truth sequences per preset from the calibration seed
   range ``seed-base + i`` (disjoint from the accuracy bench's range), objects drawn from the whole YCB set.
2. For each preset, scales the depth-error parameters of PAPER_HAND (the entry transient and the drift; the
   per-sequence scale, the structure, jitter and dropouts fixed) by one factor m, simulates the hand estimates from the same draws and
   bisects m until the mean input MRPE over the set meets the paper's (150.72 / 137.63 mm). Prints the
   calibrated values and the input MPJPE / MRPE (mean, median) / JM they give; copy them into PAPER_HAND.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

PAPER_MRPE = {"dexycb": 150.72, "hoi4d": 137.63}


def _input_metrics(gt, hand_model, hand_profile, fps: float) -> dict[str, float]:
    from reisom_core.metrics.pose import mpjpe_mm, mrpe_mm
    from reisom_core.metrics.smoothness import jerk_magnitude
    from reisom_core.evaluation import input_hand_world
    from reisom_core.synth.hand_estimates import simulate_hand_estimates
    from reisom_core.synth.sequence import hand_rng

    obs, _ = simulate_hand_estimates(hand_rng(gt.seed), hand_model, hand_profile, gt.hand_pose, gt.betas, gt.transl,
                                     gt.T_world_cam, gt.intrinsics, gt.visible, gt.hand_occluded, fps)
    _, j = input_hand_world(hand_model, gt, obs)
    m = np.asarray(gt.visible, bool) & np.asarray(obs.valid, bool)
    inter = (np.asarray(gt.stage) == 1) & np.asarray(obs.valid, bool)
    return {"mpjpe_mm": mpjpe_mm(j, gt.joints_world, m), "mrpe_mm": mrpe_mm(j[:, 0], gt.joints_world[:, 0], m),
            "jm": float(jerk_magnitude(j, fps, inter))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cache", required=True)
    ap.add_argument("--sequences", type=int, default=16)
    ap.add_argument("--seed-base", type=int, default=900_000)
    ap.add_argument("--size", default="160x120")
    ap.add_argument("--presets", default="dexycb,hoi4d")
    args = ap.parse_args()
    import torch

    from reisom_core.errors import InputError
    from reisom_core.hand import load_hand_model
    from reisom_core.synth import SynthConfig, generate_sequence
    from reisom_core.synth.objects import ycb_names
    from reisom_core.synth.profiles import PAPER_HAND, HandEstimateProfile
    from reisom_core.synth.sequence import load_gt, save_gt

    torch.set_num_threads(1)
    w, h = (int(v) for v in args.size.split("x"))
    hm = load_hand_model("right")
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    names = ycb_names()
    report = {}
    for preset in args.presets.split(","):
        gts = []
        for i in range(args.sequences):
            seed = args.seed_base + (0 if preset == "dexycb" else 50_000) + i
            path = cache / f"{preset}_{seed}.npz"
            if not path.exists():
                obj = "ycb:" + names[int(np.random.default_rng(seed).integers(len(names)))]
                try:
                    seq = generate_sequence(SynthConfig(object=obj, seed=seed, profile=preset, width=w, height=h,
                                                        raw_only=True), hand_model=hm)
                except InputError as exc:
                    print(f"{preset} seed {seed} {obj}: skipped ({exc})", flush=True)
                    continue
                save_gt(path, seq.gt)
                print(f"{preset} seed {seed} {obj}: generated", flush=True)
            gts.append(load_gt(path))
        base = PAPER_HAND[preset]

        def metrics_at(m: float) -> list[dict[str, float]]:
            prof = HandEstimateProfile(**{**base, "entry_depth_sigma": base["entry_depth_sigma"] * m,
                                          "depth_drift_sigma_per_sqrt_s": base["depth_drift_sigma_per_sqrt_s"] * m})
            return [_input_metrics(g, hm, prof, 30.0) for g in gts]

        lo, hi = 0.2, 5.0
        for _ in range(10):
            mid = (lo * hi) ** 0.5
            mean = float(np.mean([r["mrpe_mm"] for r in metrics_at(mid)]))
            lo, hi = (mid, hi) if mean < PAPER_MRPE[preset] else (lo, mid)
        m = (lo * hi) ** 0.5
        rows = metrics_at(m)
        out = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
        out["mrpe_median_mm"] = float(np.median([r["mrpe_mm"] for r in rows]))
        report[preset] = {"sequences": len(gts), "factor": m,
                          "entry_depth_sigma": base["entry_depth_sigma"] * m,
                          "depth_drift_sigma_per_sqrt_s": base["depth_drift_sigma_per_sqrt_s"] * m, "input": out}
        print(json.dumps({preset: report[preset]}, indent=1), flush=True)
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
