"""Synthetic hands through the real CPU hand stage: does MediaPipe find the rendered hand, and how far is the fitted
hand from the ground truth?

Per sequence (a preset's raw RGB-D frames, ``generate_sequence``; seeds ``seed_base + i``, the object drawn from the
whole YCB set by the seed, as ``reisom bench accuracy`` does, so nothing is tuned to named seeds): the hand stage
(``MediaPipeHandEstimator.update_all`` frame by frame: MediaPipe in video mode, re-detection on crops, the converged
RGB-D fit) and, on the frames where the true hand is visible:
- detection rate (frames with a hand of any side; ``redetected`` = found only by the crop re-detection);
- on detected frames, the hand of the true side if the stage gave one (else its most confident): root-aligned MPJPE,
  PA-MPJPE, wrist error (camera frame, mm), 2D keypoint error of the fitted joints (px), side correct.
Summary: detection over all visible frames, per-sequence mean / median / worst, the same for MPJPE.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from reisom_core.errors import InputError


@dataclass
class SynthHandBenchConfig:
    seeds: int = 4
    seed_base: int = 0  # sequences seed_base + i, i < seeds
    profile: str = "dexycb"
    frames: int | None = None  # None: the preset's (dexycb: 52)
    width: int = 640
    height: int = 480
    fit: bool = True  # False: MediaPipe's depth-lifted keypoints (no hand-model fit; faster)
    forearm: bool = True
    side: str = "right"  # the rendered hand's side
    hand_overrides: dict = None  # MediaPipeHandConfig field -> value (e.g. {"handedness_fit_frames": 0})
    max_seed_retries: int = 3  # a seed whose object has no verified grasp is replaced by seed + 100000 k


def camera_joints(gt) -> np.ndarray:
    """Ground-truth MANO21 joints in each frame's camera frame (T, 21, 3)."""
    T_cam_world = np.linalg.inv(gt.T_world_cam)
    return np.einsum("tij,tkj->tki", T_cam_world[:, :3, :3], gt.joints_world) + T_cam_world[:, None, :3, 3]


def run_hand_stage(seq, config=None) -> tuple[list, int]:
    """The CPU hand stage frame by frame over a synthetic sequence, then (offline) each track's early estimates
    refitted with its settled side: (per frame the list of HandEstimates, the number of frames found only by
    re-detection)."""
    from reisom_core.perception.config import MediaPipeHandConfig
    from reisom_core.perception.hands_mediapipe import MediaPipeHandEstimator
    from reisom_core.types import Frame

    gt = seq.gt
    est = MediaPipeHandEstimator(config or MediaPipeHandConfig())
    est.keep_history = True
    try:
        frames = [Frame(i, float(gt.stamps_s[i]), seq.rgb[i], seq.depth_m[i], gt.intrinsics)
                  for i in range(gt.num_frames)]
        out = est.update_frames(frames)  # the detection a frame ahead in its worker, as the driver runs it
        est.relabel_tracks(frames, out)  # as the offline driver does once every frame is seen
        est.smooth_tracks(frames, out)  # (temporal_smoothing) as the driver does after its backward search
        return out, est.frames_redetected
    finally:
        est.close()


def score_hand_stage(seq, hands_per_frame: list) -> dict:
    """Detection and accuracy of the stage's hands against the sequence's ground truth (see the module doc)."""
    from reisom_core.bench.perception import procrustes_aligned

    gt = seq.gt
    K = gt.intrinsics.K
    gj = camera_joints(gt)
    vis = np.asarray(gt.visible, bool)
    det = np.array([bool(h) for h in hands_per_frame]) & vis
    r = {"visible": int(vis.sum()), "detected": int(det.sum()),
         "detection_rate": float(det.sum() / max(vis.sum(), 1))}
    rows = []
    for t in np.flatnonzero(det):
        hs = hands_per_frame[t]
        same = [h for h in hs if h.side == gt.side]
        h = max(same or hs, key=lambda h: h.confidence)
        j, g = np.asarray(h.joints_cam, np.float64), gj[t]
        uvz = j @ K.T
        guv = g @ K.T
        rows.append((np.linalg.norm((j - j[:1]) - (g - g[:1]), axis=1).mean() * 1000,
                     np.linalg.norm(procrustes_aligned(j, g) - g, axis=1).mean() * 1000,
                     np.linalg.norm(j[0] - g[0]) * 1000,
                     np.linalg.norm(uvz[:, :2] / uvz[:, 2:] - guv[:, :2] / guv[:, 2:], axis=1).mean(),
                     float(h.side == gt.side)))
    a = np.array(rows).reshape(-1, 5)
    for k, name in enumerate(("mpjpe_mm", "pa_mpjpe_mm", "wrist_err_mm", "kp2d_err_px", "side_correct")):
        r[name] = float(a[:, k].mean()) if len(a) else float("nan")
    r["mpjpe_median_mm"] = float(np.median(a[:, 0])) if len(a) else float("nan")
    return r


def _distribution(x: list[float]) -> dict:
    x = np.asarray([v for v in x if np.isfinite(v)], float)
    if not len(x):
        return {"mean": float("nan"), "median": float("nan"), "worst": float("nan")}
    return {"mean": float(x.mean()), "median": float(np.median(x)), "worst": float(x.max())}


def run_synth_hand_benchmark(config: SynthHandBenchConfig, log=print) -> dict:
    from reisom_core.perception.config import MediaPipeHandConfig
    from reisom_core.synth import SynthConfig, generate_sequence
    from reisom_core.synth.objects import ycb_names

    names = ycb_names()
    per_seq, skipped = [], []
    for i in range(config.seeds):
        seq = None
        for retry in range(config.max_seed_retries):
            s = config.seed_base + i + 100_000 * retry
            obj = "ycb:" + names[int(np.random.default_rng(s).integers(len(names)))]
            try:
                t0 = time.perf_counter()
                seq = generate_sequence(SynthConfig(object=obj, seed=s, profile=config.profile, frames=config.frames,
                                                    width=config.width, height=config.height, raw_only=True,
                                                    forearm=config.forearm, side=config.side))
                gen_s = time.perf_counter() - t0
                break
            except InputError as exc:
                skipped.append({"seed": s, "object": obj, "reason": str(exc)})
                log(f"  seed {s} {obj}: skipped ({exc})")
        if seq is None:
            continue
        t0 = time.perf_counter()
        hands, redetected = run_hand_stage(seq, MediaPipeHandConfig(fit_mano=config.fit,
                                                                    **(config.hand_overrides or {})))
        stage_s = time.perf_counter() - t0
        r = score_hand_stage(seq, hands)
        r.update(seed=s, object=obj, task=seq.gt.task, redetected=int(redetected), generate_s=round(gen_s, 1),
                 stage_s=round(stage_s, 1))
        per_seq.append(r)
        log(f"  seed {s} {obj} ({seq.gt.task}): detected {r['detected']}/{r['visible']} visible frames "
            f"({redetected} by re-detection), MPJPE {r['mpjpe_mm']:.1f} mm (PA {r['pa_mpjpe_mm']:.1f}), wrist "
            f"{r['wrist_err_mm']:.1f} mm, 2D {r['kp2d_err_px']:.1f} px, side correct {r['side_correct']:.2f}")
    vis = sum(r["visible"] for r in per_seq)
    out = {"config": dict(config.__dict__), "sequences": per_seq, "skipped": skipped,
           "detection_rate": float(sum(r["detected"] for r in per_seq) / max(vis, 1)),
           "detection_per_sequence": _distribution([r["detection_rate"] for r in per_seq]),
           "mpjpe_mm_per_sequence": _distribution([r["mpjpe_mm"] for r in per_seq]),
           "pa_mpjpe_mm_per_sequence": _distribution([r["pa_mpjpe_mm"] for r in per_seq]),
           "wrist_err_mm_per_sequence": _distribution([r["wrist_err_mm"] for r in per_seq])}
    # the detection distribution's "worst" is its lowest rate
    out["detection_per_sequence"]["worst"] = float(min((r["detection_rate"] for r in per_seq), default=np.nan))
    return out


def format_report(rep: dict) -> str:
    f = lambda v: "-" if not np.isfinite(v) else f"{v:.1f}"  # noqa: E731
    lines = ["| seed | object | detected | det % | MPJPE | PA-MPJPE | wrist | 2D px | side ok |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rep["sequences"]:
        lines.append(f"| {r['seed']} | {r['object']} | {r['detected']}/{r['visible']} | "
                     f"{f(100 * r['detection_rate'])} | {f(r['mpjpe_mm'])} | {f(r['pa_mpjpe_mm'])} | "
                     f"{f(r['wrist_err_mm'])} | {f(r['kp2d_err_px'])} | {f(r['side_correct'])} |")
    d, m = rep["detection_per_sequence"], rep["mpjpe_mm_per_sequence"]
    lines += ["", f"detection on visible frames: {100 * rep['detection_rate']:.1f} % overall; per sequence mean "
              f"{100 * d['mean']:.1f}, median {100 * d['median']:.1f}, worst {100 * d['worst']:.1f} %",
              f"root-aligned MPJPE per sequence (mm): mean {f(m['mean'])}, median {f(m['median'])}, "
              f"worst {f(m['worst'])}"]
    return "\n".join(lines)
