"""Why a reconstruction's MPJPE depends on the evaluation's alignment: each result (a result bag, e.g. a ``reisom
bench live --keep`` folder's live.mcap, or an offline result folder) against a ground truth gt.npz on the first
result's frames, aligned by frame 0's object pose (the bench's default) and by its camera pose, with the angle
between the result's object frame and the ground truth mesh's at that frame (a fused object model has its own).

    PYTHONPATH=$PWD:$PWD/ros_ws/src/reisom_nodes python tools/live_mpjpe_alignment.py GT.npz live=KEEP/live.mcap \
        offline=RESULT_DIR
"""
import dataclasses
import sys

import numpy as np


from reisom_core.io.result_bag import read_result_bag
from reisom_core.synth.sequence import load_gt
from reisom_core.evaluation import alignment
from reisom_nodes.cli.bench.live import _subset

gt = load_gt(sys.argv[1])
runs = {}
for p in sys.argv[2:]:
    name, path = p.split("=")
    if path.endswith(".mcap"):
        runs[name] = read_result_bag(path)
    else:
        from reisom_core.io.results import load_result
        runs[name] = load_result(path).result
live_ns = np.round(np.asarray(runs["live"].stamps_s) * 1e9).astype(np.int64)
gt_ns = np.round(np.asarray(gt.stamps_s) * 1e9).astype(np.int64)
def ang(R):
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))
for name, res in runs.items():
    res_ns = np.round(np.asarray(res.stamps_s) * 1e9).astype(np.int64)
    common = np.intersect1d(np.intersect1d(gt_ns, res_ns), live_ns)
    gi, ri = np.searchsorted(gt_ns, common), np.searchsorted(res_ns, common)
    print(f"== {name}: {len(common)} common frames, first {common[0]/1e9:.3f}s, grasp frame {res.grasp_frame}")
    for al in ("object", "camera"):
        from reisom_core.evaluation import evaluate_against_gt
        sg, sr = _subset(gt, gi, len(gt_ns)), _subset(res, ri, len(res_ns))
        if sr.grasp_frame is not None:
            later = np.flatnonzero(ri >= res.grasp_frame); sr = dataclasses.replace(sr, grasp_frame=int(later[0]) if later.size else None)
        m = evaluate_against_gt(sg, None, sr, align=al)["reisom"]
        A = alignment(sg, sr, al)
        print(f"  align {al}: MPJPE {m['mpjpe_mm']:.1f} MRPE {m['mrpe_mm']:.1f}")
    # the object alignment's rotation vs the camera alignment's (how wrong the object's frame-0 rotation is)
    sg, sr = _subset(gt, gi, len(gt_ns)), _subset(res, ri, len(res_ns))
    Ao, Ac = alignment(sg, sr, "object"), alignment(sg, sr, "camera")
    print(f"  object vs camera alignment rotation: {ang(Ao[:3,:3] @ Ac[:3,:3].T):.1f} deg; "
          f"object pose at the first frame vs GT (in camera frame): {ang((np.linalg.inv(sr.T_world_cam[0]) @ sr.T_world_obj[0])[:3,:3].T @ (np.linalg.inv(sg.T_world_cam[0]) @ sg.T_world_obj[0])[:3,:3]):.1f} deg")
    # per-frame angle of result's object (camera frame) vs GT over the frames
    Tco = np.linalg.inv(sr.T_world_cam) @ sr.T_world_obj
    Tg = np.linalg.inv(sg.T_world_cam) @ sg.T_world_obj
    a = [ang(Tco[k,:3,:3].T @ Tg[k,:3,:3]) for k in range(len(common))]
    print("  object rotation error per frame (deg), every 10th:", " ".join(f"{x:.0f}" for x in a[::10]))
