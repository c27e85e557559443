"""Contact matching on a known configuration: a box in front of the camera, hand vertices with known normals."""

import numpy as np
import trimesh

from reisom_core.optim.contacts import match_contacts
from reisom_core.types import CameraIntrinsics

K = CameraIntrinsics(fx=500.0, fy=500.0, cx=159.5, cy=119.5, width=320, height=240)


def _setup():
    box = trimesh.creation.box(extents=[0.1, 0.1, 0.1])  # object frame: [-0.05, 0.05]^3
    T_cam_obj = np.eye(4)
    T_cam_obj[2, 3] = 0.5  # box spans z in [0.45, 0.55] in the camera frame
    verts = np.array([[[0.01, 0.0, 0.45],  # on the near face, normal away from the camera (pressed on it)
                       [0.0, 0.02, 0.56],  # behind the far face, normal towards the camera (finger behind)
                       [0.2, 0.0, 0.5],  # projects outside the box's mask
                       [0.0, 0.0, -0.1]]])  # behind the camera
    normals = np.array([[[0, 0, 1.0], [0, 0, -1.0], [0, 0, 1.0], [0, 0, 1.0]]])
    return box, T_cam_obj[None], verts, normals


def test_geometric_rule_pairs_touching_surfaces():
    box, T, v, n = _setup()
    pairs = match_contacts(v, n, np.arange(4), box.vertices, box.faces, T, K, side_rule="geometric")
    assert sorted(pairs.vertex.tolist()) == [0, 1]
    got = {int(i): p for i, p in zip(pairs.vertex, pairs.point_obj)}
    # vertex 0: first hit = the near face z_obj = -0.05 exactly at the vertex
    assert np.allclose(got[0], [0.01, 0.0, -0.05], atol=1e-9)
    # vertex 1: last hit = the far face z_obj = +0.05 on the ray through it
    assert np.allclose(got[1], [0.0, 0.02 * 0.55 / 0.56, 0.05], atol=1e-9)
    assert pairs.front.tolist() == [v_ == 1 for v_ in pairs.vertex.tolist()]
    assert set(pairs.frame.tolist()) == {0}


def test_paper_rule_as_printed():
    box, T, v, n = _setup()
    pairs = match_contacts(v, n, np.arange(4), box.vertices, box.faces, T, K, side_rule="paper")
    got = {int(i): p for i, p in zip(pairs.vertex, pairs.point_obj)}
    # normal z > 0 (faces away) -> last hit; z < 0 (faces the camera) -> first hit
    assert np.allclose(got[0], [0.01 * 0.55 / 0.45, 0.0, 0.05], atol=1e-9)
    assert np.allclose(got[1], [0.0, 0.02 * 0.45 / 0.56, -0.05], atol=1e-9)


def test_pairs_follow_the_object_pose_and_distance_filter():
    box, T, v, n = _setup()
    # move the object (and the hand with it) 0.1 m to the right: object-frame points are unchanged
    T2 = T.copy()
    T2[0, 0, 3] = 0.1
    v2 = v.copy()
    v2[0, :2, 0] += 0.1
    p1 = match_contacts(v, n, np.arange(2), box.vertices, box.faces, T, K)
    p2 = match_contacts(v2, n, np.arange(2), box.vertices, box.faces, T2, K)
    # the rays differ (new viewpoint on the box) but the near-face point is the same object point
    assert np.allclose(p1.point_obj[p1.vertex == 0], p2.point_obj[p2.vertex == 0], atol=1e-9)
    close = match_contacts(v, n, np.arange(2), box.vertices, box.faces, T, K, max_pair_distance_m=0.005)
    assert close.vertex.tolist() == [0]  # vertex 1 is 1 cm from its far-face point
    none = match_contacts(v[:, 2:], n[:, 2:], np.arange(2), box.vertices, box.faces, T, K)
    assert none.num_pairs == 0


def test_pairs_on_lost_object_poses_do_not_count_as_evidence():
    """ContactConfig.tracked_poses_only (an option, off by default): pairs on frames whose object pose was
    interpolated are dropped."""
    from reisom_core.optim import ReconstructConfig
    from reisom_core.optim.contacts import ContactPairs

    pairs = ContactPairs(np.array([0, 0, 1, 2, 3, 3]), np.arange(6), np.zeros((6, 3)), np.ones(6, bool))
    kept = pairs.on_frames(np.array([True, False, True, False]))
    assert kept.frame.tolist() == [0, 0, 2] and kept.vertex.tolist() == [0, 1, 3]
    assert ContactPairs.empty().on_frames(np.zeros(4, bool)).num_pairs == 0
    assert not ReconstructConfig().contacts.tracked_poses_only
