"""Per-stage MRPE diagnosis of the optimizer on fresh synthetic sequences (issue 13): which stage or term makes a
good input worse.

For each sequence (seed ``seed_base + i``, object drawn by the seed like the accuracy bench) and each profile it
runs ``reconstruct`` under a set of variants (the default, the acceptance off, the evidence gate's offset withheld,
the "correction" grasp alignment, the oracles of the error budget, ...) and splits MRPE (first visible frame
aligned) into its ground-truth grasping-stage and interaction-stage frames, next to the input's. Also reports the
wrist error at the first visible frame and at the first interaction frame, which is what MRPE's alignment turns into
an offset of every later frame. Writes JSON lines to ``--out`` and prints one line per (sequence, variant).

    PYTHONPATH=. nice -n 10 python tools/diagnose_stages.py --sequences 3 --preset dexycb --profiles mild,paper \
        --out /tmp/diag.jsonl
"""

from __future__ import annotations

import argparse
import copy
import json
import random
import sys
import time

import numpy as np


def variants(names: list[str]):
    from reisom_core.optim.config import ReconstructConfig

    out = {}
    for n in names:
        c = ReconstructConfig()
        if n == "default" or n.startswith("oracle:"):
            pass
        elif n == "no_acceptance":
            c.acceptance.enabled = False
        elif n == "no_offset":
            c.evidence.z = 1e6  # w ~ 0: the contact offset withheld
        elif n == "full_offset":
            c.evidence.enabled = False
        elif n == "correction":
            c.grasping.alignment = "correction"
        elif n == "no_interaction_opt":
            c.interaction.steps = 0
        elif n == "no_grasping_opt":
            c.grasping.steps = 0
        elif n.startswith("set:"):  # set:a.b=value, several joined by '&'
            for item in n[4:].split("&"):
                key, val = item.split("=")
                obj = c
                parts = key.split(".")
                for p in parts[:-1]:
                    obj = getattr(obj, p)
                cur = getattr(obj, parts[-1])
                setattr(obj, parts[-1], type(cur)(val) if not isinstance(cur, bool) else val.lower() == "true")
        else:
            raise SystemExit(f"unknown variant {n}")
        out[n] = c
    return out


def split_rows(seq, result, hand_model, per=None):
    """MRPE over all visible frames, over the GT grasping / interaction frames, and the raw wrist errors."""
    from reisom_core.evaluation import alignment, input_hand_world
    from reisom_core.metrics import per_frame_root_error_mm
    from reisom_core.synth.hand_estimates import hand_forward

    gt = seq.gt
    per = per or seq.perception
    vis = np.asarray(gt.visible, bool)
    inter = np.asarray(gt.stage) == 1
    gw = gt.joints_world[:, 0]
    _, j_in = input_hand_world(hand_model, gt, per.hand)
    valid = np.asarray(per.hand.valid, bool)
    _, j_r = hand_forward(hand_model, result.hand.hand_pose, result.hand.betas, result.hand.transl)
    A = alignment(gt, result)
    rw = j_r[:, 0] @ A[:3, :3].T + A[:3, 3]
    e_in = per_frame_root_error_mm(j_in[:, 0], gw, vis & valid)
    e_r = per_frame_root_error_mm(rw, gw, vis)
    out = {}
    for name, e, m in (("in", e_in, vis & valid), ("re", e_r, vis)):
        out[f"{name}_all"] = float(np.nanmean(e[m]))
        out[f"{name}_G"] = float(np.nanmean(e[m & ~inter])) if (m & ~inter).any() else float("nan")
        out[f"{name}_I"] = float(np.nanmean(e[m & inter])) if (m & inter).any() else float("nan")
    # absolute wrist errors (mm) at the first visible frame and at the first GT interaction frame
    t0 = int(np.flatnonzero(vis)[0])
    ti = int(np.flatnonzero(inter)[0]) if inter.any() else t0
    out["abs_re_t0"] = float(1000 * np.linalg.norm(rw[t0] - gw[t0]))
    out["abs_re_ti"] = float(1000 * np.linalg.norm(rw[ti] - gw[ti]))
    out["t0"], out["t_grasp_gt"], out["t_grasp_re"] = t0, int(gt.grasp_frame), result.grasp_frame
    # diagnostic only (not the metric): reisom's MRPE aligned at the input's first frame (visible and detected)
    # instead of the first visible one, which may be a frame the motion prior completed
    t0_in = int(np.flatnonzero(vis & valid)[0])
    err = 1000 * np.linalg.norm((rw - gw) - (rw[t0_in] - gw[t0_in]), axis=1)
    out["re_all_at_input_t0"] = float(err[vis].mean())
    out["t0_input"] = t0_in
    return out


def suite_sequences(preset: str, profiles: list[str], seed_base: int | None, first: int, count: int, size: str,
                    hand_model, log=print):
    """The standard suite's scenes of ``preset``, sequences ``first`` .. ``first + count - 1`` of ``seed_base`` (drawn
    when None, and printed), each under every hand-error profile of ``profiles`` ("paper", "mild"): yields (seed,
    variant, sequence), the variant named as ``reisom bench accuracy`` names it."""
    from reisom_core.bench.accuracy import HOI4D_SEED_OFFSET, SUITES, AccuracyConfig, _generate
    from reisom_core.synth.sequence import with_hand_profile

    sb = seed_base if seed_base is not None else random.randrange(10**6, 10**9)
    log(f"seed base {sb}", flush=True)
    w, h = (int(x) for x in size.split("x"))
    cfg = AccuracyConfig(width=w, height=h)
    for i in range(first, first + count):
        seed0 = sb + (HOI4D_SEED_OFFSET if preset == "hoi4d" else 0) + i
        base, seed, _ = _generate(preset, i, seed0, cfg, SUITES["standard"], hand_model, log)
        if base is None:
            continue
        for profile in profiles:
            variant = preset if profile == "paper" else f"{preset}-mild"
            yield seed, variant, (base if profile == "paper" else with_hand_profile(base, variant, hand_model))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sequences", type=int, default=3)
    ap.add_argument("--preset", default="dexycb")
    ap.add_argument("--profiles", default="mild,paper")
    ap.add_argument("--seed-base", type=int, default=None)
    ap.add_argument("--variants", default="default,no_acceptance,no_offset,full_offset,correction,"
                                          "oracle:gt_object_poses,oracle:gt_camera_poses,oracle:gt_contacts")
    ap.add_argument("--size", default="160x120")
    ap.add_argument("--only-missed-first", action="store_true",
                    help="run only the (sequence, profile) pairs whose estimator missed the first visible frame")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    import torch

    from reisom_core.bench.oracles import oracle_input
    from reisom_core.evaluation import evaluate_against_gt
    from reisom_core.hand import load_hand_model
    from reisom_core.optim.reconstruct import reconstruct

    torch.set_num_threads(1)
    hand_model = load_hand_model("right")
    names = a.variants.split(",")
    vs = variants(names)
    with open(a.out, "a") as fo:
        for seed, variant, seq in suite_sequences(a.preset, a.profiles.split(","), a.seed_base, 0, a.sequences,
                                                  a.size, hand_model):
            vis = np.asarray(seq.gt.visible, bool)
            if a.only_missed_first and (vis & np.asarray(seq.perception.hand.valid, bool)).argmax() == vis.argmax():
                print(f"{seed} {variant}: first visible frame estimated, skipped", flush=True)
                continue
            for n in names:
                per, oracle = seq.perception, None
                if n.startswith("oracle:"):
                    per, oracle = oracle_input(seq, n.split(":", 1)[1], hand_model)
                t = time.perf_counter()
                res = reconstruct(per, copy.deepcopy(vs[n]), hand_model=hand_model, contact_oracle=oracle)
                rows = evaluate_against_gt(seq.gt, per.hand, res, hand_model=hand_model)
                sp = split_rows(seq, res, hand_model, per)
                eg = res.evidence_gate
                st = eg.get("stages", {})
                rec = {"seed": seed, "object": seq.gt.object_name, "variant": variant, "run": n,
                       "s": time.perf_counter() - t, **sp,
                       "iv_re": rows["reisom"]["iv_mean_cm3"], "iv_dag": rows["dagger"]["iv_mean_cm3"],
                       "jm_re": rows["reisom"]["jm"], "jm_in": rows["input"]["jm"],
                       "gate": eg.get("decision"), "w": eg.get("weight"), "off_mm": 1000 * eg.get("offset_m", 0),
                       "acc_I": st.get("interaction", {}).get("decision"),
                       "acc_G": st.get("grasping", {}).get("decision")}
                fo.write(json.dumps(rec) + "\n")
                fo.flush()
                print(f"{seed} {variant:12s} {n:26s} MRPE in {sp['in_all']:6.1f} (G {sp['in_G']:6.1f} I "
                      f"{sp['in_I']:6.1f}) re {sp['re_all']:6.1f} (G {sp['re_G']:6.1f} I {sp['re_I']:6.1f}) "
                      f"[at input t0 {sp['t0_input']}: {sp['re_all_at_input_t0']:6.1f}] abs t0 {sp['abs_re_t0']:5.1f} ti "
                      f"{sp['abs_re_ti']:5.1f} t* {sp['t_grasp_gt']}/"
                      f"{sp['t_grasp_re']} IV {rec['iv_re']:.2f}/{rec['iv_dag']:.2f} JM {rec['jm_re']:.2f}/"
                      f"{rec['jm_in']:.2f} gate {rec['gate']} w={rec['w'] if rec['w'] is None else round(rec['w'], 2)}"
                      f" off {rec['off_mm']:.0f} acc {rec['acc_I']}/{rec['acc_G']}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
