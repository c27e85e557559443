"""The mask stage's tracker (BoxDepthMaskTracker, default config) on a synthesized bag's frames at several
strides (1: every frame, as offline; 6: 5 Hz of a 30 fps camera, as live), against the ground truth object mask
rendered from the ground truth mesh and pose (not occlusion-aware: recall under a grasping hand is against the
whole object). EXCLUDE=1: the ground truth hand mask is given as the exclusion mask (the best the live
``use_hands`` can do); EXCLUDE=dilate: dilated by 2 px. Prints per stride the lost frames, IoU, precision, recall.

    PYTHONPATH=$PWD python tools/mask_tracker_strides.py BAG GT.npz 1,6
"""
import sys, numpy as np
from reisom_core.io.sequence_bag import read_raw_frames
from reisom_core.perception.masks_box import BoxDepthMaskTracker
from reisom_core.perception.config import BoxMaskConfig
from reisom_core.geometry.rasterize import render_mask
from reisom_core.geometry import se3

bag, gtp = sys.argv[1], sys.argv[2]
strides = [int(s) for s in sys.argv[3].split(",")]
gt = np.load(gtp)
raw = read_raw_frames(bag)
frames = list(raw)
V, F = gt["obj_vertices"], gt["obj_faces"]
def gt_mask(i):
    T_co = np.linalg.inv(gt["T_world_cam"][i]) @ gt["T_world_obj"][i]
    return render_mask(se3.transform_points(T_co, V), F, frames[i].intrinsics)
gtm = [gt_mask(i) for i in range(len(frames))]
import torch, os
from reisom_core.hand import load_hand_model
hm = load_hand_model(str(gt["side"]), kind=str(gt["hand_model"]))
with torch.no_grad():
    out = hm(torch.as_tensor(gt["hand_pose"], dtype=torch.float32), torch.as_tensor(np.tile(gt["betas"], (len(frames), 1)), dtype=torch.float32), torch.as_tensor(gt["transl"], dtype=torch.float32))
hv = out.vertices.double().numpy()
hf = np.asarray(hm.faces, np.int64) if hasattr(hm, "faces") else hm.faces_np
def hand_mask(i):
    T_cw = np.linalg.inv(gt["T_world_cam"][i])
    return render_mask(se3.transform_points(T_cw, hv[i]), hf, frames[i].intrinsics)
hmask = [hand_mask(i) for i in range(len(frames))] if os.environ.get("EXCLUDE") else None
import cv2
if hmask is not None and os.environ.get("EXCLUDE") == "dilate":
    hmask = [cv2.dilate(m.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0 for m in hmask]
obj_z = [float((np.linalg.inv(gt["T_world_cam"][i]) @ gt["T_world_obj"][i])[2, 3]) for i in range(len(frames))]
lift = [float(gt["T_world_obj"][i][2, 3] - gt["T_world_obj"][0][2, 3]) for i in range(len(frames))]
print("grasp frame", int(gt["grasp_frame"]), "object lifted by (cm) every 10th:", " ".join(f"{100*l:.0f}" for l in lift[::10]))
for stride in strides:
    tr = BoxDepthMaskTracker(BoxMaskConfig())
    p = raw.prompt
    idx = list(range(p.frame_index, len(frames), stride))
    out = []
    for k, i in enumerate(idx):
        est = tr.reset(frames[i], p) if k == 0 else tr.update(frames[i], None if hmask is None else hmask[i])
        m = est.mask
        inter = (m & gtm[i]).sum(); union = (m | gtm[i]).sum()
        out.append((i, est.lost, inter / max(union, 1), int(m.sum()), tr._depth, obj_z[i], inter / max(m.sum(), 1), inter / max(gtm[i].sum(), 1), int(gtm[i].sum())))
    lost = [o for o in out if o[1]]
    first_lost = lost[0][0] if lost else None
    iou = np.array([o[2] for o in out])
    print(f"stride {stride}: {len(out)} frames, lost {len(lost)} (first at frame {first_lost}), IoU mean {iou.mean():.2f}, "
          f"frames with IoU<0.3: {int((iou < 0.3).sum())}")
    print("   frame:lost IoU precision recall area/GTarea: " + " ".join(f"{o[0]}:{'L' if o[1] else '.'}{o[2]:.2f} {o[6]:.2f} {o[7]:.2f} {o[3]}/{o[8]}" for o in out[:: max(1, len(out) // 25)]))
