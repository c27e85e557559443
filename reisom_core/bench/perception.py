"""Perception benchmark: per-stage accuracy against ground truth on synthetic RGB-D sequences (reisom_core.synth),
per-frame latency, and the hand stage on the real annotated images and the real hand video in shared/data/real.

Figures: mask IoU; camera pose error (mm / deg, relative to frame 0); object pose error (cm / deg) with the
object's true mesh given as a mesh file (same object frame up to the recorded centring) and, for the fused model,
of its motion relative to frame 0; hand detection rate, 2D keypoint error (px), MPJPE (mm, camera frame and
root-relative); latency (ms per frame, median) per stage and frames/s of masks + scene + pose together.
"""

from __future__ import annotations

import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reisom_core.geometry import so3
from reisom_core.shared_data import real_data_dir
from ..perception import Frame, ObjectPrompt, PerceptionConfig, build_backends, run_perception_detailed, select_backends
from ..perception.adapters.haptic import default_intrinsics
from ..perception.config import MediaPipeHandConfig, MeshFileConfig
from ..perception.hands_mediapipe import MediaPipeHandEstimator
from ..perception.object_mesh import MeshFileModeler
from ..synth import SynthConfig, generate_sequence
from reisom_core.types import Frame

REAL_DIR = real_data_dir()

# MediaPipe index j -> InterHand2.6M index (its order: thumb4..1, forefinger4..1, middle4..1, ring4..1, pinky4..1,
# wrist); FreiHAND / OneHand10K / Panoptic are already in MediaPipe order.
MP_TO_INTERHAND = np.array([20, 3, 2, 1, 0, 7, 6, 5, 4, 11, 10, 9, 8, 15, 14, 13, 12, 19, 18, 17, 16])


def _rot_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    return float(np.degrees(so3.geodesic_angle(np.asarray(R_b, dtype=np.float64), np.asarray(R_a, dtype=np.float64))))


def _median_ms(x: list[float]) -> float:
    return float(np.median(x) * 1000.0) if x else float("nan")


def procrustes_aligned(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """``pred`` similarity-aligned to ``gt`` (rotation, translation, scale)."""
    mp, mg = pred.mean(0), gt.mean(0)
    P, G = pred - mp, gt - mg
    U, S, Vt = np.linalg.svd(P.T @ G)
    D = np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))])
    R = (U @ D @ Vt).T
    s = np.trace(np.diag(S) @ D) / max((P ** 2).sum(), 1e-12)
    return s * P @ R.T + mg


# ------------------------------------------------------------------------------------------------- synthetic
@dataclass
class SynthCase:
    camera: str  # "static" | "moving"
    seed: int
    object: str = "ycb:006_mustard_bottle"


def bench_synthetic(case: SynthCase, frames: int, width: int = 640, height: int = 480,
                    with_hands: bool = True, log=print) -> dict:
    """Run the CPU perception stages over one synthetic sequence; accuracy and latency per stage."""
    import trimesh

    t0 = time.perf_counter()
    s = generate_sequence(SynthConfig(object=case.object, frames=frames, seed=case.seed, camera=case.camera,
                                      width=width, height=height))
    gt = s.gt
    log(f"  synth {case.camera} seed {case.seed}: {len(s.rgb)} frames {width}x{height} "
        f"({time.perf_counter() - t0:.1f} s to generate)")
    intr = gt.intrinsics
    frames_ = [Frame(i, float(gt.stamps_s[i]), s.rgb[i], s.depth_m[i], intr) for i in range(len(s.rgb))]
    prompt = ObjectPrompt(frame_index=int(s.prompt_frame), box_xyxy=s.prompt_box_xyxy)
    T_cam_obj_gt = np.linalg.inv(gt.T_world_cam) @ gt.T_world_obj
    T_scene_cam_gt = np.linalg.inv(gt.T_world_cam[0]) @ gt.T_world_cam
    out: dict = {"camera": case.camera, "seed": case.seed, "object": case.object, "frames": len(frames_)}

    with tempfile.TemporaryDirectory() as tmp:
        mesh_path = Path(tmp) / "object.ply"
        trimesh.Trimesh(gt.obj_vertices, gt.obj_faces, process=False).export(mesh_path)
        for variant in ("mesh_file", "tsdf_fusion"):
            cfg = PerceptionConfig()
            if variant == "mesh_file":
                cfg.object_model.mesh.path = str(mesh_path)
            stages = ("mask", "scene", "object_model", "pose") + (("hand",) if with_hands and variant ==
                                                                  "mesh_file" else ())
            backends = build_backends(cfg, stages=stages)
            run = run_perception_detailed(frames_, prompt, cfg, backends=backends,
                                          with_hands="hand" in stages)
            seq = run.sequence
            r: dict = {}
            vis = gt.T_world_obj is not None
            obj_px = s.object_mask.reshape(len(frames_), -1).sum(1)
            ok = (np.arange(len(frames_)) >= s.prompt_frame) & (obj_px > 50)
            ious = [(m & g).sum() / max((m | g).sum(), 1) for m, g in zip(seq.masks[ok], s.object_mask[ok])]
            r["mask_iou_mean"] = float(np.mean(ious))
            r["mask_lost_frames"] = int(sum(m.lost for m in run.masks))
            cam_t = [np.linalg.norm(a[:3, 3] - b[:3, 3]) * 1000 for a, b in zip(seq.T_scene_cam, T_scene_cam_gt)]
            cam_r = [_rot_deg(a[:3, :3], b[:3, :3]) for a, b in zip(seq.T_scene_cam, T_scene_cam_gt)]
            r["camera_err_mm_mean"], r["camera_err_mm_max"] = float(np.mean(cam_t)), float(np.max(cam_t))
            r["camera_err_deg_mean"] = float(np.mean(cam_r))
            r["camera_static_detected"] = bool(run.cameras[-1].static)
            valid = seq.obj.valid & ok
            r["pose_valid_frames"] = f"{int(valid.sum())}/{int(ok.sum())}"
            if variant == "mesh_file":
                T_src = run.model.T_source_obj
                T_gt_model = T_cam_obj_gt @ T_src  # the centred model frame's true pose
            else:  # fused model: compare motion relative to the first tracked frame
                f0 = int(np.flatnonzero(valid)[0]) if valid.any() else 0
                T_gt_model = T_cam_obj_gt @ np.linalg.inv(T_cam_obj_gt[f0]) @ seq.obj.T_cam_obj[f0]
            te = [np.linalg.norm(a[:3, 3] - b[:3, 3]) * 100 for a, b in
                  zip(seq.obj.T_cam_obj[valid], T_gt_model[valid])]
            re = [_rot_deg(a[:3, :3], b[:3, :3]) for a, b in zip(seq.obj.T_cam_obj[valid], T_gt_model[valid])]
            r["object_err_cm_mean"] = float(np.mean(te)) if te else float("nan")
            r["object_err_cm_median"] = float(np.median(te)) if te else float("nan")
            r["object_err_deg_mean"] = float(np.mean(re)) if re else float("nan")
            r["object_err_deg_median"] = float(np.median(re)) if re else float("nan")
            for k, v in run.timings_s.items():
                r[f"latency_ms_{k}"] = _median_ms(v[1:])
            per_frame = np.array(run.timings_s["mask"][1:]) + np.array(run.timings_s["scene"][1:]) + \
                np.array(run.timings_s["pose"][1:])
            r["fps_mask_scene_pose"] = float(1.0 / np.median(per_frame)) if len(per_frame) else float("nan")
            if "hand" in stages:
                r.update(_synthetic_hand_figures(run, gt, seq, intr))
                backends.hand.close()
            out[variant] = r
            log(f"    {variant}: " + ", ".join(f"{k}={_fmt(v)}" for k, v in r.items()))
    return out


def _synthetic_hand_figures(run, gt, seq, intr) -> dict:
    """Detection rate on frames where the true hand is visible; 2D keypoint and 3D joint errors there."""
    joints_cam_gt = np.einsum("tij,tkj->tki", np.linalg.inv(gt.T_world_cam)[:, :3, :3], gt.joints_world) + \
        np.linalg.inv(gt.T_world_cam)[:, None, :3, 3]
    vis = np.asarray(gt.visible, bool)
    det = seq.hand.valid & vis
    r = {"hand_detection_rate": float(det.sum() / max(vis.sum(), 1)),
         "hand_side_correct": float(np.mean([seq.hand.side == gt.side])) if det.any() else float("nan")}
    if det.any():
        uv = joints_cam_gt[..., :2] / joints_cam_gt[..., 2:] * [intr.fx, intr.fy] + [intr.cx, intr.cy]
        r["hand_kp2d_err_px"] = float(np.linalg.norm(seq.hand.keypoints_2d[det] - uv[det], axis=-1).mean())
        jc = seq.hand.joints_cam[det]
        r["hand_mpjpe_cam_mm"] = float(np.linalg.norm(jc - joints_cam_gt[det], axis=-1).mean() * 1000)
        rr = (jc - jc[:, :1]) - (joints_cam_gt[det] - joints_cam_gt[det][:, :1])
        r["hand_mpjpe_rootrel_mm"] = float(np.linalg.norm(rr, axis=-1).mean() * 1000)
    return r


# ---------------------------------------------------------------------------------------------------- real
def _coco_items(folder: Path, json_name: str):
    data = json.loads((folder / json_name).read_text())
    by_id = {im["id"]: im for im in data["images"]}
    return [(by_id[a["image_id"]], a) for a in data["annotations"]]


def bench_real_images(log=print) -> dict:
    """MediaPipe on the real annotated images: detection rate, 2D error, handedness, InterHand 3D error."""
    import cv2

    root = REAL_DIR / "mmpose_hand_testdata"
    if not root.is_dir():
        log(f"  real images: {root} absent, skipped")
        return {}
    est = MediaPipeHandEstimator(MediaPipeHandConfig(static_image_mode=True, fit_mano=False, max_num_hands=2,
                                                     min_detection_confidence=0.3))
    res: dict = {}

    def best_match(dets, kp_gt, valid):
        if not dets:
            return None
        errs = [np.linalg.norm(d.keypoints_px[valid] - kp_gt[valid], axis=1).mean() for d in dets]
        i = int(np.argmin(errs))
        return dets[i], errs[i]

    for name, json_name, side_of in (("freihand", "test_freihand.json", lambda im, a: "right"),
                                     ("onehand10k", "test_onehand10k.json", lambda im, a: None),
                                     ("panoptic", "test_panoptic.json",
                                      lambda im, a: "left" if im["file_name"].endswith("_l.jpg") else "right")):
        folder = root / name
        items = _coco_items(folder, json_name)
        n_det, errs, errs_norm, side_ok, lat = 0, [], [], [], []
        for im, a in items:
            rgb = cv2.cvtColor(cv2.imread(str(folder / im["file_name"])), cv2.COLOR_BGR2RGB)
            t = time.perf_counter()
            dets = est.detect(rgb)
            lat.append(time.perf_counter() - t)
            kp = np.array(a["keypoints"], float).reshape(21, 3)
            valid = kp[:, 2] > 0
            m = best_match(dets, kp[:, :2], valid)
            if m is None:
                continue
            det, e = m
            n_det += 1
            errs.append(e)
            x, y, w, h = a["bbox"]
            errs_norm.append(e / max(w, h))
            want = side_of(im, a)
            if want is not None:
                side_ok.append(det.side == want)
        res[name] = {"images": len(items), "detection_rate": n_det / max(len(items), 1),
                     "kp2d_err_px_mean": float(np.mean(errs)) if errs else float("nan"),
                     "kp2d_err_over_box_mean": float(np.mean(errs_norm)) if errs_norm else float("nan"),
                     "handedness_correct": (float(np.mean(side_ok)) if side_ok else float("nan")),
                     "latency_ms_median": _median_ms(lat)}
        log(f"  {name}: " + ", ".join(f"{k}={_fmt(v)}" for k, v in res[name].items()))
    res["interhand2.6m"] = _bench_interhand(est, root / "interhand2.6m")
    log("  interhand2.6m: " + ", ".join(f"{k}={_fmt(v)}" for k, v in res["interhand2.6m"].items()))
    est.close()
    return res


def _bench_interhand(est, folder: Path) -> dict:
    import cv2

    data = json.loads((folder / "test_interhand2.6m_data.json").read_text())
    j3d = json.loads((folder / "test_interhand2.6m_joint_3d.json").read_text())
    cams = json.loads((folder / "test_interhand2.6m_camera.json").read_text())
    hands_total, det, e2d, e3d_rr, e3d_pa, side_ok = 0, 0, [], [], [], []
    for im in data["images"]:
        cap, cam, fi = str(im["capture"]), str(im["camera"]), str(im["frame_idx"])
        c = cams[cap]
        R = np.array(c["camrot"][cam], float)
        pos = np.array(c["campos"][cam], float)
        f = np.array(c["focal"][cam], float)
        pp = np.array(c["princpt"][cam], float)
        rec = j3d[cap][fi]
        Xw = np.array(rec["world_coord"], float)
        jv = np.array(rec["joint_valid"], float).reshape(-1) > 0
        Xc = (R @ (Xw - pos).T).T / 1000.0  # metres, camera frame
        uv = Xc[:, :2] / Xc[:, 2:] * f + pp
        rgb = cv2.cvtColor(cv2.imread(str(folder / im["file_name"])), cv2.COLOR_BGR2RGB)
        dets = est.detect(rgb)
        for side, off in (("right", 0), ("left", 21)):
            idx = MP_TO_INTERHAND + off
            if not jv[idx].all():
                continue
            hands_total += 1
            if not dets:
                continue
            errs = [np.linalg.norm(d.keypoints_px - uv[idx], axis=1).mean() for d in dets]
            k = int(np.argmin(errs))
            if errs[k] > 0.5 * np.ptp(uv[idx], axis=0).max():  # a detection of the other hand
                continue
            d = dets[k]
            det += 1
            e2d.append(errs[k])
            side_ok.append(d.side == side)
            gt_rr = Xc[idx] - Xc[idx][0]
            pr_rr = d.world_m - d.world_m[0]  # MediaPipe's metric hand-centred 3D (camera-aligned axes)
            e3d_rr.append(np.linalg.norm(pr_rr - gt_rr, axis=1).mean() * 1000)
            e3d_pa.append(np.linalg.norm(procrustes_aligned(d.world_m, Xc[idx]) - Xc[idx], axis=1).mean() * 1000)
    return {"hands": hands_total, "detection_rate": det / max(hands_total, 1),
            "kp2d_err_px_mean": float(np.mean(e2d)) if e2d else float("nan"),
            "rootrel_mpjpe_mm": float(np.mean(e3d_rr)) if e3d_rr else float("nan"),
            "pa_mpjpe_mm": float(np.mean(e3d_pa)) if e3d_pa else float("nan"),
            "handedness_correct": float(np.mean(side_ok)) if side_ok else float("nan")}


def bench_real_video(max_frames: int | None = None, log=print) -> dict:
    """The 621-frame real hand video: detection rate, latency (with MANO IK), temporal jitter, and agreement with
    dex-retargeting's MediaPipe reference joints (a detector output, not ground truth)."""
    import pickle

    import cv2

    folder = REAL_DIR / "dexretargeting_human_hand_video"
    video = folder / "human_hand_video.mp4"
    if not video.is_file():
        log(f"  real video: {video} absent, skipped")
        return {}
    cap = cv2.VideoCapture(str(video))
    W, H = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    intr = default_intrinsics(W, H)
    est = MediaPipeHandEstimator(MediaPipeHandConfig(hand_model="auto"), side="right")
    kps, worlds, lat, sides, found = [], [], [], [], []
    i = 0
    while True:
        ok, bgr = cap.read()
        if not ok or (max_frames and i >= max_frames):
            break
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        t = time.perf_counter()
        dets = est.detect(rgb)
        h = None
        if dets:
            d = max(dets, key=lambda d: d.score)
            h = est.estimate(d, Frame(i, i / 30.0, rgb, None, intr), None)
            est._last_index = i
        lat.append(time.perf_counter() - t)
        found.append(h is not None)
        kps.append(d.keypoints_px if h is not None else np.full((21, 2), np.nan))
        worlds.append(d.world_m if h is not None else np.full((21, 3), np.nan))
        if h is not None:
            sides.append(h.side)
        i += 1
    est.close()
    kps, worlds, found = np.array(kps), np.array(worlds), np.array(found)
    acc2d = np.abs(kps[2:] - 2 * kps[1:-1] + kps[:-2])
    acc3d = np.linalg.norm(worlds[2:] - 2 * worlds[1:-1] + worlds[:-2], axis=-1)
    res = {"frames": int(len(found)), "resolution": f"{W}x{H}", "detection_rate": float(found.mean()),
           "right_hand_labelled_right": float(np.mean([s == "right" for s in sides])) if sides else float("nan"),
           "latency_ms_median_mediapipe_plus_ik": _median_ms(lat),
           "fps": float(1.0 / np.median(lat)) if lat else float("nan"),
           "jitter_kp2d_px_per_frame2": float(np.nanmean(np.linalg.norm(acc2d, axis=-1))),
           "jitter_world_mm_per_frame2": float(np.nanmean(acc3d) * 1000)}
    ref_file = folder / "human_joint_right.pkl"
    if ref_file.is_file():
        with open(ref_file, "rb") as fh:
            ref = pickle.load(fh)
        n = min(len(ref), len(worlds))
        errs = [np.linalg.norm(procrustes_aligned(worlds[t], np.asarray(ref[t])) - np.asarray(ref[t]),
                               axis=1).mean() * 1000 for t in range(n) if found[t]]
        res["pa_mpjpe_vs_reference_mm"] = float(np.mean(errs)) if errs else float("nan")
    log("  video: " + ", ".join(f"{k}={_fmt(v)}" for k, v in res.items()))
    return res


def _fmt(v) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def run_perception_benchmark(frames: int = 40, seeds: tuple[int, ...] = (0,), cameras: tuple[str, ...] = ("static",
                             "moving"), width: int = 640, height: int = 480, real: bool = True,
                             video_frames: int | None = None, with_hands: bool = True, log=print) -> dict:
    """The whole benchmark; returns every figure as a JSON-able dict."""
    import torch

    torch.set_num_threads(1)
    out: dict = {"synthetic": [], "real_images": {}, "real_video": {}}
    log("synthetic sequences (CPU backends):")
    for cam in cameras:
        for seed in seeds:
            out["synthetic"].append(bench_synthetic(SynthCase(cam, seed), frames, width, height, with_hands,
                                                    log=log))
    if real:
        log("real annotated hand images (MediaPipe, static image mode):")
        out["real_images"] = bench_real_images(log=log)
        log("real hand video (MediaPipe video mode + MANO IK):")
        out["real_video"] = bench_real_video(video_frames, log=log)
    return out
