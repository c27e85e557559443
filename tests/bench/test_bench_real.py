"""``reisom bench real``'s scoring (the paper's metrics on a camera-frame trajectory) and report, on made-up
trajectories with known errors; the benchmark itself runs by its command, not in the tests."""

import numpy as np

from reisom_core.bench.real import ROW_KEYS, format_report, json_ready, score_row


def test_score_row_measures_known_offsets():
    T = 10
    rng = np.random.default_rng(0)
    gt = rng.normal(0, 0.03, (T, 21, 3)) + [0, 0, 0.6]
    pred = gt + [0.02, 0, 0]  # a constant 2 cm wrist offset: MPJPE 0, MRPE 0, wrist error 20 mm
    pred[5:, 17] += [0, 0.021, 0]  # one joint 21 mm off in the last 5 frames: MPJPE 1 mm there
    scored = np.ones(T, bool)
    scored[0] = False  # first scored frame is 1
    r = score_row(pred, gt, scored, np.zeros(T, bool), 30.0)
    assert set(ROW_KEYS) <= set(r)
    np.testing.assert_allclose(r["mpjpe_mm"], 5 / 9 * 1.0, atol=1e-6)
    np.testing.assert_allclose([r["mrpe_mm"], r["mrpe_median_mm"]], 0.0, atol=1e-6)
    np.testing.assert_allclose([r["wrist_err_mm"], r["wrist_err_median_mm"]], 20.0, atol=1e-6)
    assert np.isnan(r["jm"]) and np.isnan(r["iv_mean_cm3"])  # no held frame, no meshes
    # a drift after the first frame shows in MRPE
    drift = pred + np.linspace(0, 0.09, T)[:, None, None] * [1, 0, 0]
    r2 = score_row(drift, gt, scored, np.ones(T, bool), 30.0)
    assert r2["mrpe_mm"] > 30
    assert np.isfinite(r2["jm"]) and r2["jm"] > 0  # held frames: jerk is scored


def test_report_lists_views_mean_and_paper_rows():
    row = dict.fromkeys(ROW_KEYS, 1.0)
    rep = {"paper_dexycb": {"mpjpe_mm": 7.67, "mrpe_mm": 45.71, "iv_mean_cm3": 0.14, "id_mean_mm": 7.72,
                            "jm": 1.96, "input_mrpe_mm": 150.72, "input_mpjpe_mm": 7.88},
           "dexycb": {"sequence": "/x/20200709_141754", "object": "002_master_chef_can",
                      "views": [{"serial": "836212060125",
                                 "rows": {"input": row, "reisom": row, "reisom_common": row}}],
                      "mean": {"input": row, "reisom": row, "reisom_common": row}}}
    text = format_report(rep)
    assert "| 836212060125 | input |" in text and "| mean | reisom |" in text and "45.71" in text
    assert "| mean | reisom_common |" in text  # the reconstruction on the input's frames, beside the paper's row
    assert json_ready({"a": float("nan"), "b": np.float32(2.0)}) == {"a": None, "b": 2.0}


def test_the_hand_oracle_refit_replaces_mediapipes_evidence_with_ground_truth():
    """The diagnosis of ``--hand-oracle``: a detection whose keypoints and relative 3D are both wrong, refitted
    with the ground truth in their place, lands on the ground truth (root-aligned); with one of them only, between."""
    import torch

    from reisom_core.bench.real import _oracle_refit
    from reisom_core.hand import load_hand_model
    from reisom_core.hand.joints import MANO21_TO_MEDIAPIPE
    from reisom_core.perception.config import MediaPipeHandConfig
    from reisom_core.perception.hands_mediapipe import HandDetection2D, MediaPipeHandEstimator
    from reisom_core.types import CameraIntrinsics, Frame

    model = load_hand_model("right", kind="open")
    torch.manual_seed(3)
    pose = torch.zeros(1, 48)
    pose[0, :3] = torch.tensor([0.3, -1.2, 0.4])
    pose[0, 3:] = torch.randn(45) * 0.2
    g = model(pose, torch.zeros(10), torch.tensor([[0.05, -0.02, 0.6]])).joints[0].double().numpy()
    intr = CameraIntrinsics(600.0, 600.0, 320.0, 240.0, 640, 480)
    frame = Frame(0, 0.0, np.zeros((480, 640, 3), np.uint8), None, intr)
    rng = np.random.default_rng(0)
    px = g[:, :2] / g[:, 2:] * 600 + [320, 240] + rng.normal(0, 12, (21, 2))
    rel = (g - g.mean(0)) + rng.normal(0, 0.015, (21, 3))
    det = HandDetection2D(px[MANO21_TO_MEDIAPIPE], rel[MANO21_TO_MEDIAPIPE], "right", "Left", 0.9)
    est = MediaPipeHandEstimator(MediaPipeHandConfig(hand_model="open", betas_frames=0))
    try:
        def err(oracle):
            j = _oracle_refit(est, det, frame, g, oracle).joints_cam
            return np.linalg.norm((j - j[:1]) - (g - g[:1]), axis=1).mean()

        e_none, e_kp, e_both = err(set()), err({"keypoints"}), err({"keypoints", "relative3d"})
    finally:
        est.close()
    assert e_both < 0.004 and e_kp < e_none and e_none > 0.008, (e_none, e_kp, e_both)
