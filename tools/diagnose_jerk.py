"""Where the reconstruction's jerk comes from (issue 13): per-window jerk of the input and of reisom on fresh
synthetic sequences, split by where the window lies and by what moves.

For each sequence (seed ``seed_base + i``, object drawn by the seed like the accuracy bench), profile and variant
(``tools/diagnose_stages.py``'s variants) it runs ``reconstruct`` and scores JM as ``reisom evaluate``'s
``reisom_common`` row does (GT interaction frames the estimator gave, windows of 4 consecutive such frames). Each
window's jerk (mean over the 21 joints, 10 m/s^3) is assigned to one region, first match wins:
``junction`` (the window touches reisom's t* or t*+1..t*+2), ``end`` (the last 3 frames of the sequence),
``filled`` (a frame the estimator gave but reisom rejected or a frame next to an estimator gap), ``interior``.
It also splits each row's JM into the wrist's jerk (joint 0 only) and the articulation's (joints relative to the
wrist), and prints the ground truth's JM. One JSON line per (sequence, variant) to ``--out``.

    PYTHONPATH=. nice -n 10 python tools/diagnose_jerk.py --sequences 3 --preset dexycb --profiles paper,mild \
        --variants default --out /tmp/jerk.jsonl
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time

import numpy as np


def window_jerk(joints: np.ndarray, fps: float) -> np.ndarray:
    """Per window t (frames t..t+3), the mean over joints of |third difference| * fps^3 / 10 (JM's scale)."""
    from reisom_core.metrics import jerk_per_frame

    return jerk_per_frame(joints, fps).mean(-1) / 10.0


def regions(T: int, sel: np.ndarray, t_star: int | None, observed: np.ndarray, valid: np.ndarray) -> dict:
    """Masks over the T-3 windows: which windows JM uses (``used``) and the region each belongs to."""
    win = sel[3:] & sel[2:-1] & sel[1:-2] & sel[:-3]
    idx = np.arange(T - 3)
    touches = lambda frames: np.array([any(f in frames for f in range(t, t + 4)) for t in idx])  # noqa: E731
    junction = touches(set(range(t_star, t_star + 3))) if t_star is not None else np.zeros(T - 3, bool)
    end = touches(set(range(T - 3, T)))
    gap = ~observed | (valid & ~observed)
    near_gap = set(np.flatnonzero(gap).tolist()) | set((np.flatnonzero(gap) + 1).tolist()) \
        | set((np.flatnonzero(gap) - 1).tolist())
    filled = touches(near_gap)
    out = {"junction": win & junction}
    out["end"] = win & end & ~out["junction"]
    out["filled"] = win & filled & ~out["junction"] & ~out["end"]
    out["interior"] = win & ~out["junction"] & ~out["end"] & ~out["filled"]
    out["used"] = win
    return out


def split_jm(joints: np.ndarray, fps: float, used: np.ndarray) -> tuple[float, float, float]:
    """(JM, the wrist's JM, the articulation's JM) over the used windows."""
    if not used.any():
        return float("nan"), float("nan"), float("nan")
    all_ = window_jerk(joints, fps)[used].mean()
    wrist = window_jerk(joints[:, :1], fps)[used].mean()
    art = window_jerk(joints[:, 1:] - joints[:, :1], fps)[used].mean()
    return float(all_), float(wrist), float(art)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sequences", type=int, default=3)
    ap.add_argument("--preset", default="dexycb")
    ap.add_argument("--profiles", default="paper,mild")
    ap.add_argument("--seed-base", type=int, default=None)
    ap.add_argument("--first", type=int, default=0, help="index of the first sequence")
    ap.add_argument("--variants", default="default")
    ap.add_argument("--size", default="160x120")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    import torch

    sys.path.insert(0, __file__.rsplit("/", 1)[0])
    from diagnose_stages import suite_sequences, variants

    from reisom_core.bench.oracles import oracle_input
    from reisom_core.evaluation import alignment, input_hand_world
    from reisom_core.hand import load_hand_model
    from reisom_core.optim.reconstruct import reconstruct
    from reisom_core.synth.hand_estimates import hand_forward

    torch.set_num_threads(1)
    hand_model = load_hand_model("right")
    names = a.variants.split(",")
    vs = variants(names)
    with open(a.out, "a") as fo:
        for seed, variant, seq in suite_sequences(a.preset, a.profiles.split(","), a.seed_base, a.first,
                                                  a.sequences, a.size, hand_model):
            gt, per = seq.gt, seq.perception
            T = gt.num_frames
            fps = 1.0 / float(np.median(np.diff(gt.stamps_s)))
            valid = np.asarray(per.hand.valid, bool)
            sel = (np.asarray(gt.stage) == 1) & valid
            _, j_in = input_hand_world(hand_model, gt, per.hand)
            for n in names:
                t = time.perf_counter()
                per_n, oracle = per, None
                if n.startswith("oracle:"):
                    per_n, oracle = oracle_input(seq, n.split(":", 1)[1], hand_model)
                res = reconstruct(per_n, copy.deepcopy(vs[n]), hand_model=hand_model, contact_oracle=oracle)
                _, j_r = hand_forward(hand_model, res.hand.hand_pose, res.hand.betas, res.hand.transl)
                A = alignment(gt, res)
                j_r = j_r @ A[:3, :3].T + A[:3, 3]
                reg = regions(T, sel, res.grasp_frame, np.asarray(res.observed, bool), valid)
                wj_in, wj_re = window_jerk(j_in, fps), window_jerk(j_r, fps)
                rec = {"seed": seed, "object": gt.object_name, "variant": variant, "run": n,
                       "s": time.perf_counter() - t, "t_grasp_gt": int(gt.grasp_frame),
                       "t_grasp_re": res.grasp_frame, "T": T}
                for name, j in (("in", j_in), ("re", j_r), ("gt", gt.joints_world)):
                    jm = split_jm(j, fps, reg["used"])
                    rec[f"jm_{name}"], rec[f"jm_{name}_wrist"], rec[f"jm_{name}_art"] = jm
                vis = np.asarray(gt.visible, bool) & valid
                for name, j in (("in", j_in), ("re", j_r)):  # root-aligned MPJPE on the input's frames, mm
                    d = (j - j[:, :1]) - (gt.joints_world - gt.joints_world[:, :1])
                    rec[f"mpjpe_{name}"] = float(1000 * np.linalg.norm(d[vis], axis=-1).mean())
                nu = max(int(reg["used"].sum()), 1)
                for r in ("junction", "end", "filled", "interior"):
                    m = reg[r]
                    rec[f"n_{r}"] = int(m.sum())
                    # each region's share of JM (sum over its windows / all used windows)
                    rec[f"in_{r}"] = float(wj_in[m].sum() / nu)
                    rec[f"re_{r}"] = float(wj_re[m].sum() / nu)
                used = np.flatnonzero(reg["used"])
                if used.size:
                    k = used[np.argsort(wj_re[used] - wj_in[used])[::-1][:3]]
                    rec["worst_windows"] = [[int(x), round(float(wj_in[x]), 2), round(float(wj_re[x]), 2)]
                                            for x in k]
                fo.write(json.dumps(rec) + "\n")
                fo.flush()
                print(f"{seed} {variant:12s} {n:20s} t* {rec['t_grasp_gt']}/{rec['t_grasp_re']} "
                      f"JM in {rec['jm_in']:.2f} (w {rec['jm_in_wrist']:.2f} a {rec['jm_in_art']:.2f}) "
                      f"re {rec['jm_re']:.2f} (w {rec['jm_re_wrist']:.2f} a {rec['jm_re_art']:.2f}) "
                      f"gt {rec['jm_gt']:.2f} | re-in by region: "
                      + " ".join(f"{r} {rec[f're_{r}'] - rec[f'in_{r}']:+.2f}({rec[f'n_{r}']})"
                                 for r in ("junction", "end", "filled", "interior"))
                      + f" MPJPE {rec['mpjpe_in']:.2f}->{rec['mpjpe_re']:.2f} worst {rec.get('worst_windows')}",
                      flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
