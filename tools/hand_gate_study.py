"""Per-detection study of the relative-3D orientation choice on the shared DexYCB sequence (a diagnosis, not a
benchmark): every scored detection of the CPU hand stage refitted cold twice, with MediaPipe's relative 3D compared
after its own best rotation (``relative3d_free_rotation="depth"``, the frame gate off) and as given ("off", the old
fit); per view the mean root-aligned MPJPE of each, of the per-detection better one (a ground-truth oracle: the
ceiling of any binary choice between the two), and of run-time rules choosing between them (the sensor residual
ratio of the two fits, the angle between their orientations), with each rule's correlation with the gain.

    REISOM_SHARED_DATA=/work/shared/data python tools/hand_gate_study.py [--views S1,S2] [--json out.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np


def study(views: list[str]) -> list[dict]:
    from reisom_core.bench.real import dexycb_root, open_view
    from reisom_core.configio import load_yaml
    from reisom_core.io.importers.dexycb import camera_serials
    from reisom_core.perception import PerceptionConfig
    from reisom_core.perception.hand_fit import HandFitter, rodrigues, rotation_angle
    from reisom_core.perception.hands_mediapipe import MediaPipeHandEstimator

    seq = dexycb_root() / "20200709_141754"
    placeholder = (np.zeros((4, 3)), np.zeros((1, 3), np.int64), float("nan"), float("nan"))
    rows = []
    for serial in views or camera_serials(seq):
        _, frames, gt = open_view(seq, serial, None, placeholder)
        pcfg = load_yaml(PerceptionConfig, None, [])
        cfg = pcfg.hand.mediapipe
        est = MediaPipeHandEstimator(cfg, side=pcfg.hand.side)
        est.keep_history = True
        vis = np.asarray(gt.visible, bool)
        try:
            per_frame = est.update_frames(frames)
            est.relabel_tracks(frames, per_frame)
            dets = {(i, d.side): d for i, d, _ in est._history}
            for f, hands in zip(frames, per_frame):
                if not hands or not vis[f.index]:
                    continue
                h = max(hands, key=lambda h: h.confidence)
                d = dets.get((f.index, h.side))
                if d is None:
                    continue
                fitter = est._fitter(d.side)
                ev, _, _ = est._evidence(d, f, None, fitter)
                g = gt.joints_world[f.index]
                row = {"view": serial, "frame": int(f.index)}
                for mode in ("depth", "off"):
                    ft = HandFitter(fitter.model, dataclasses.replace(cfg, relative3d_free_rotation=mode,
                                                                      relative3d_frame_gate_deg=0.0))
                    ft.set_betas(fitter.betas)
                    r = ft.fit_detached(ev)
                    row[mode] = {"mpjpe_mm": float(np.linalg.norm((r.joints - r.joints[0]) - (g - g[0]),
                                                                  axis=1).mean() * 1000),
                                 "evidence": float(r.evidence_cost), "pose": r.hand_pose[:3].tolist()}
                R = rodrigues(np.array(row["off"]["pose"])) @ rodrigues(np.array(row["depth"]["pose"])).T
                row["angle_between_deg"] = float(np.degrees(rotation_angle(R)))
                rows.append(row)
        finally:
            est.close()
    return rows


def summary(rows: list[dict]) -> str:
    views = sorted({r["view"] for r in rows})
    free = np.array([r["depth"]["mpjpe_mm"] for r in rows])
    old = np.array([r["off"]["mpjpe_mm"] for r in rows])
    of = np.array([r["view"] for r in rows])

    def per_view(pick: np.ndarray) -> str:
        m = [pick[of == v].mean() for v in views]
        return " / ".join(f"{x:.2f}" for x in m) + f", mean {np.mean(m):.2f}"

    lines = [f"views {' / '.join(v[:3] for v in views)}; {len(rows)} detections",
             f"free rotation (cold): {per_view(free)}", f"old fit (cold): {per_view(old)}",
             f"better of the two by ground truth (ceiling): {per_view(np.minimum(free, old))}"]
    rules = {"sensor residual ratio old/free": np.array([r["off"]["evidence"] / max(r["depth"]["evidence"], 1e-12)
                                                         for r in rows]),
             "angle between the two fits' orientations (deg)": np.array([r["angle_between_deg"] for r in rows])}
    for name, x in rules.items():
        lines.append(f"{name}: correlation with the old fit's gain {np.corrcoef(x, free - old)[0, 1]:.2f}")
        for q in (0.2, 0.4, 0.6):
            t = np.quantile(x, q)
            lines.append(f"  old fit where <= {t:.2f} ({q:.0%} of detections): {per_view(np.where(x <= t, old, free))}")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--views", default="", help="comma-separated DexYCB camera serials (default: every view)")
    ap.add_argument("--json", default=None, help="also write the per-detection rows to this JSON file")
    args = ap.parse_args()
    rows = study([v for v in args.views.split(",") if v])
    print(summary(rows))
    if args.json:
        from reisom_core.io.atomic import atomic_write_json

        atomic_write_json(args.json, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
