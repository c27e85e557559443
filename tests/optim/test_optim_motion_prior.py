"""The motion prior: kinematic completion (observed frames unchanged, gaps smooth, leading frames from the initial
pose), the one builder, and the EgoAllo adapter through everything that runs without EgoAllo's code and weights
(its conversions, its errors, and its whole complete() path against a recording stand-in for EgoAllo's modules)."""

import sys
import textwrap
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from reisom_core.errors import InputError, ModelUnavailableError
from reisom_core.geometry import so3
from reisom_core.geometry import se3
from reisom_core.optim import motion_prior_egoallo as egoallo
from reisom_core.optim.config import EgoAlloConfig, MotionPriorConfig
from reisom_core.optim.motion_prior import (KinematicCompletion, MotionContext, MotionPrior, build_motion_prior,
                                            keyframe_velocity, require_motion_prior)


def test_interior_gap_slerp_and_min_jerk():
    n = 11
    pose = np.zeros((n, 48))
    pose[10, 3:6] = [0.0, 0.0, 1.0]
    transl = np.zeros((n, 3))
    transl[10] = [0.1, 0.0, 0.0]
    obs = np.zeros(n, bool)
    obs[[0, 10]] = True
    prior = KinematicCompletion(MotionPriorConfig())
    assert isinstance(prior, MotionPrior)
    p, t = prior.complete(obs, pose, transl)
    assert np.allclose(p[5, 3:6], [0, 0, 0.5], atol=1e-9)  # slerp halfway about a fixed axis
    assert np.allclose(t[5], [0.05, 0, 0], atol=1e-12)  # min-jerk is symmetric
    assert np.all(np.diff(t[:, 0]) >= -1e-12)  # monotone
    assert t[1, 0] < 0.01 * 0.2  # starts slowly (zero velocity, zero acceleration)
    assert np.allclose(p[obs], pose[obs]) and np.allclose(t[obs], transl[obs])


def test_leading_frames_start_back_along_the_approach():
    n = 10
    pose = np.zeros((n, 48))
    pose[:, 3:] = 0.4
    transl = np.zeros((n, 3))
    transl[:, 2] = 0.5 - 0.01 * np.arange(n)  # approaching along -z when observed
    obs = np.arange(n) >= 4
    cfg = MotionPriorConfig(approach_distance_m=0.1, relax_fingers=0.5, extrapolate_speed=False)
    p, t = KinematicCompletion(cfg).complete(obs, pose, transl)
    assert np.allclose(t[0], transl[4] + [0, 0, 0.1], atol=1e-9)
    assert np.allclose(p[0, 3:], 0.2)
    # by default the 4 leading frames go back at the first observed speed (1 cm/frame): where the hand was
    _, t_x = KinematicCompletion(MotionPriorConfig(approach_distance_m=0.1)).complete(obs, pose, transl)
    assert np.allclose(t_x[0], transl[0], atol=1e-9)
    # capped by approach_distance_m
    _, t_c = KinematicCompletion(MotionPriorConfig(approach_distance_m=0.02)).complete(obs, pose, transl)
    assert np.allclose(t_c[0], transl[4] + [0, 0, 0.02], atol=1e-9)
    assert np.allclose(p[4:], pose[4:])
    assert np.all(np.diff(t[:5, 2]) <= 1e-12)


def test_keyframe_velocity_is_the_least_squares_slope_of_the_observations_beside_it():
    rng = np.random.default_rng(4)
    n = 12
    transl = np.zeros((n, 3))
    transl[:, 0] = 0.02 * np.arange(n)  # 2 cm/frame
    obs = np.ones(n, bool)
    obs[7] = False
    # one frame: the difference to the adjacent observed frame (the old rule), either side
    assert np.allclose(keyframe_velocity(transl, obs, 3, +1, 1), [0.02, 0, 0])
    assert np.allclose(keyframe_velocity(transl, obs, 3, -1, 1), [0.02, 0, 0])
    assert np.allclose(keyframe_velocity(transl, obs, 6, +1, 1), 0.0)  # frame 7 unobserved
    noisy = transl + rng.normal(0, 0.01, transl.shape)
    e1 = np.linalg.norm(keyframe_velocity(noisy, obs, 2, +1, 1) - [0.02, 0, 0])
    e5 = np.linalg.norm(keyframe_velocity(noisy, obs, 2, +1, 5) - [0.02, 0, 0])
    assert e5 < 0.5 * e1, (e1, e5)
    assert np.allclose(keyframe_velocity(transl, obs, 9, -1, 5), [0.02, 0, 0])  # skips the unobserved frame 7
    assert np.allclose(keyframe_velocity(transl, obs, n - 1, +1, 5), 0.0)  # nothing after the last frame


def test_leading_frames_do_not_follow_one_noisy_step():
    """The hand is missed in the frames before its first estimate while it moves at 2 cm/frame; the estimate
    after the first one jumps 4 cm off the line (issue 13, real DexYCB view 840). The frame just before the first
    estimate, filled from the slope of the first five estimates (leading_velocity_frames, the default), stays near
    the line; filled from the one jump, it lands several centimetres away (that frame is what MRPE aligns when the
    hand is visible there)."""
    n = 20
    f = 8
    transl = np.zeros((n, 3))
    transl[:, 0] = 0.02 * np.arange(n)
    transl[f + 1, 1] += 0.04
    pose = np.zeros((n, 48))
    obs = np.arange(n) >= f
    truth = 0.02 * (f - 1)
    _, t5 = KinematicCompletion(MotionPriorConfig(leading_velocity_frames=5, approach_distance_m=0.5)).complete(
        obs, pose, transl)
    _, t1 = KinematicCompletion(MotionPriorConfig(leading_velocity_frames=1, approach_distance_m=0.5)).complete(
        obs, pose, transl)
    e5 = np.linalg.norm(t5[f - 1] - [truth, 0, 0])
    e1 = np.linalg.norm(t1[f - 1] - [truth, 0, 0])
    assert e5 < 0.015 and e1 > 2 * e5, (e1, e5)
    assert np.allclose(t5[obs], transl[obs])


def test_leading_hold_keeps_the_first_estimate():
    n = 10
    transl = np.zeros((n, 3))
    transl[:, 2] = 0.5 - 0.01 * np.arange(n)
    pose = np.full((n, 48), 0.4)
    obs = np.arange(n) >= 4
    p, t = KinematicCompletion(MotionPriorConfig(leading="hold", relax_fingers=0.5)).complete(obs, pose, transl)
    assert np.allclose(t[:4], transl[4])
    assert np.allclose(p[0, 3:], 0.2) and np.allclose(p[4:], pose[4:])  # the fingers still start relaxed


def test_trailing_hold_and_errors():
    obs = np.array([True, True, False])
    p, t = KinematicCompletion().complete(obs, np.ones((3, 48)) * 0.1, np.arange(9.0).reshape(3, 3))
    assert np.allclose(t[2], t[1])
    with pytest.raises(InputError):
        KinematicCompletion().complete(np.zeros(3, bool), np.zeros((3, 48)), np.zeros((3, 3)))


def test_build_prior():
    assert build_motion_prior(MotionPriorConfig()).name == "kinematic"
    assert isinstance(build_motion_prior(MotionPriorConfig()), KinematicCompletion)


def test_egoallo_not_installed_says_what_to_install():
    if "egoallo" in sys.modules:
        pytest.skip("an egoallo package is importable here")
    ctx = MotionContext(np.eye(4)[None].repeat(3, 0))
    with pytest.raises(ModelUnavailableError, match="git clone https://github.com/brentyi/egoallo"):
        build_motion_prior(MotionPriorConfig(kind="egoallo"), ctx)
    with pytest.raises(ModelUnavailableError, match="git clone https://github.com/brentyi/egoallo"):
        require_motion_prior(MotionPriorConfig(kind="egoallo"))  # what the CLI checks before perception
    require_motion_prior(MotionPriorConfig())


def test_egoallo_head_trajectory():
    T_wc = np.eye(4)[None].repeat(3, 0)
    # camera looking along world +x, level: optical z = world x, optical y = world -z
    T_wc[:, :3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
    T_wc[:, :3, 3] = [[0, 0, 1.5], [0.1, 0, 1.5], [0.2, 0, 1.5]]
    cpf = egoallo.cpf_from_camera(T_wc)
    np.testing.assert_allclose(cpf[0, :3, 2], [1, 0, 0])  # forward
    np.testing.assert_allclose(cpf[0, :3, 1], [0, 0, 1])  # up
    np.testing.assert_allclose(cpf[0, :3, 0], [0, 1, 0])  # left
    hand = np.array([[1.0, 1.0, 0.8]] * 3)  # 45 deg to the left of the heading at frame 0
    turned = egoallo.turn_toward(cpf, hand, 30.0)
    heading = np.degrees(np.arctan2(turned[0, 1, 2], turned[0, 0, 2]))
    assert heading == pytest.approx(30.0)  # clipped at 30 deg
    near = egoallo.turn_toward(cpf, np.array([1.0, np.tan(np.radians(10)), 1.5]), 30.0)
    assert np.degrees(np.arctan2(near[0, 1, 2], near[0, 0, 2])) == pytest.approx(10.0)
    np.testing.assert_allclose(turned[:, :3, 3], cpf[:, :3, 3])
    traj = egoallo.head_trajectory(T_wc, hand)
    assert traj.shape == (4, 7) and np.allclose(traj[0], traj[1])
    q = traj[1, :4]
    R = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
    np.testing.assert_allclose(R, turned[0, :3, :3], atol=1e-9)
    np.testing.assert_allclose(traj[1:, 4:], T_wc[:, :3, 3])


def test_egoallo_hand_rotmats_side():
    aa = Rotation.random(2 * 30, random_state=3).as_rotvec().reshape(2, 30, 3) * 0.3
    R = Rotation.from_rotvec(aa.reshape(-1, 3)).as_matrix().reshape(2, 30, 3, 3)
    np.testing.assert_allclose(egoallo.hand_rotmats_to_finger_pose(R, "right"), aa[:, 15:].reshape(2, 45), atol=1e-9)
    np.testing.assert_allclose(egoallo.hand_rotmats_to_finger_pose(R, "left"), aa[:, :15].reshape(2, 45), atol=1e-9)
    with pytest.raises(InputError):
        egoallo.hand_rotmats_to_finger_pose(R[:, :15], "right")


# A stand-in for EgoAllo's three modules that records what the adapter passes and returns known hand rotations:
# it runs the adapter's real code path (import from repo_dir, config, context, conversions) without EgoAllo.
_FAKE_EGOALLO = {
    "inference_utils.py": """
        CALLS = []
        def load_denoiser(path):
            CALLS.append(("load_denoiser", str(path)))
            return "denoiser"
    """,
    "fncsmpl.py": """
        class SmplhModel:
            @staticmethod
            def load(path):
                from egoallo.inference_utils import CALLS
                CALLS.append(("smplh", str(path)))
                return "body"
    """,
    "sampling.py": """
        import torch
        from types import SimpleNamespace
        from egoallo.inference_utils import CALLS
        LEFT, RIGHT = (0.1, 0.0, 0.0), (0.0, 0.2, 0.0)
        def _rot(aa):
            from reisom_core.geometry import so3
            return so3.axis_angle_to_matrix(torch.tensor(aa, dtype=torch.float64))
        def run_sampling_with_stitching(denoiser, body_model, guidance_mode, Ts_world_cpf, num_samples, device):
            CALLS.append(("sample", dict(denoiser=denoiser, body_model=body_model, guidance_mode=guidance_mode,
                                         Ts_world_cpf=Ts_world_cpf.clone(), num_samples=num_samples, device=device)))
            n = Ts_world_cpf.shape[0] - 1
            R = torch.cat([_rot(LEFT).expand(n, 15, 3, 3), _rot(RIGHT).expand(n, 15, 3, 3)], 1)
            return SimpleNamespace(hand_rotmats=R[None])
    """,
}


@pytest.fixture
def fake_egoallo(tmp_path):
    pkg = tmp_path / "egoallo"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    for name, src in _FAKE_EGOALLO.items():
        (pkg / name).write_text(textwrap.dedent(src))
    yield tmp_path
    for name in [m for m in sys.modules if m == "egoallo" or m.startswith("egoallo.")]:
        del sys.modules[name]
    if str(tmp_path.resolve()) in sys.path:
        sys.path.remove(str(tmp_path.resolve()))


def _egoallo_config(repo_dir, **kw) -> MotionPriorConfig:
    eg = EgoAlloConfig(repo_dir=str(repo_dir), checkpoint_dir="/ckpt/egoallo", smplh_path="/smplh/model.npz",
                       device="cpu", max_turn_deg=10.0, guidance_mode="no_hands")
    return MotionPriorConfig(kind="egoallo", egoallo=replace(eg, **kw))


def _level_cameras(n: int) -> np.ndarray:
    T = np.eye(4)[None].repeat(n, 0)  # optical frames looking along scene +x, level (scene z up)
    T[:, :3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
    T[:, :3, 3] = np.c_[np.linspace(0, 0.1, n), np.zeros(n), np.full(n, 1.5)]
    return T


def test_egoallo_adapter_honours_config_and_context(fake_egoallo):
    n = 6
    T_scene_cam = _level_cameras(n + 2)  # the optimizer's whole sequence; the segment is its first n frames
    prior = build_motion_prior(_egoallo_config(fake_egoallo), MotionContext(T_scene_cam, side="left"))
    assert isinstance(prior, MotionPrior) and prior.name == "egoallo"
    obs = np.array([False, False, True, False, True, True])
    pose = np.zeros((n, 48))
    pose[obs, 3:] = 0.05
    transl = np.zeros((n, 3))
    transl[obs] = [[1.0, 1.0, 0.8]] * 3  # 45 deg left of the camera heading
    out_pose, out_transl = prior.complete(obs, pose, transl)
    from egoallo.inference_utils import CALLS

    assert CALLS[0] == ("load_denoiser", "/ckpt/egoallo") and CALLS[1] == ("smplh", "/smplh/model.npz")
    call = CALLS[2][1]
    assert call["guidance_mode"] == "no_hands" and str(call["device"]) == "cpu" and call["num_samples"] == 1
    Ts = call["Ts_world_cpf"].double().numpy()
    assert Ts.shape == (n + 1, 7)
    # the head follows the camera in a z-up world frame (here the scene is already z up: camera up = +z) ...
    T_world_scene = egoallo.scene_world_frame(T_scene_cam[0], None)
    np.testing.assert_allclose(Ts[1:, 4:], se3.transform_points(T_world_scene, T_scene_cam[:n, :3, 3]), atol=1e-5)
    # ... turned toward the hand by at most the configured 10 deg
    q = Ts[1, :4]
    fwd = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()[:, 2]
    R_ws = T_world_scene[:3, :3]
    heading0 = (R_ws @ T_scene_cam[0, :3, :3])[:, 2]
    turn = np.degrees(np.arctan2(np.cross(heading0, fwd)[2], heading0 @ fwd))
    assert turn == pytest.approx(10.0, abs=1e-3)
    # observed frames unchanged; unobserved fingers are the left hand's sampled rotations; wrist kinematic
    np.testing.assert_allclose(out_pose[obs], pose[obs])
    np.testing.assert_allclose(out_pose[~obs, 3:], np.tile([0.1, 0.0, 0.0], 15)[None].repeat((~obs).sum(), 0),
                               atol=1e-6)
    kin_pose, kin_transl = KinematicCompletion(MotionPriorConfig()).complete(obs, pose, transl)
    np.testing.assert_allclose(out_transl, kin_transl)
    np.testing.assert_allclose(out_pose[:, :3], kin_pose[:, :3])


def test_egoallo_adapter_errors_name_the_way_out(fake_egoallo):
    ctx = MotionContext(_level_cameras(3))
    with pytest.raises(ModelUnavailableError, match="checkpoint_dir"):
        build_motion_prior(_egoallo_config(fake_egoallo, checkpoint_dir=None), ctx)
    with pytest.raises(ModelUnavailableError, match="smplh_path"):
        require_motion_prior(_egoallo_config(fake_egoallo, smplh_path=None))
    require_motion_prior(_egoallo_config(fake_egoallo))
    with pytest.raises(InputError, match="camera trajectory"):
        build_motion_prior(_egoallo_config(fake_egoallo), None)
    prior = build_motion_prior(_egoallo_config(fake_egoallo), ctx)
    with pytest.raises(InputError, match="only 3"):
        prior.complete(np.array([True, False, False, True]), np.zeros((4, 48)), np.zeros((4, 3)))
    import torch

    if not torch.cuda.is_available():  # its configured device is honoured, and refused clearly where absent
        with pytest.raises(ModelUnavailableError, match="CUDA"):
            build_motion_prior(_egoallo_config(fake_egoallo, device="cuda"), ctx)


@pytest.mark.slow
def test_reconstruct_gives_egoallo_the_camera_trajectory(fake_egoallo, hand_model, gt_sequence):
    from reisom_core.optim import ReconstructConfig, reconstruct

    s = gt_sequence.sequence
    cfg = ReconstructConfig()
    cfg.interaction.steps = 10
    cfg.grasping.steps = 5
    cfg.sdf_resolution = 32
    cfg.motion_prior = _egoallo_config(fake_egoallo)
    res = reconstruct(s, cfg, hand_model)
    from egoallo.inference_utils import CALLS

    Ts = CALLS[-1][1]["Ts_world_cpf"].double().numpy()
    n = Ts.shape[0] - 1
    assert n == res.grasp_frame + 2  # frames 0..t* and the interaction stage's first frame as the anchor
    T_world_scene = egoallo.scene_world_frame(s.T_scene_cam[0], s.scene_points)
    np.testing.assert_allclose(Ts[1:, 4:], se3.transform_points(T_world_scene, s.T_scene_cam[:n, :3, 3]), atol=1e-4)


def test_leading_fill_stays_within_its_start_distance_of_the_first_estimate():
    """11 leading frames before the first estimate, whose next estimate jumps 25 cm (a depth jump of a monocular
    estimator): the minimum-jerk curve multiplied that end velocity by the fill's length and swung the fill about
    half a metre. Bounded, no leading frame is farther from the first estimate than the prescribed start, and
    with the frames' stamps the end velocity is at most the plausible hand speed."""
    n, f = 30, 11
    transl = np.zeros((n, 3))
    transl[:, 0] = 0.01 * np.arange(n)
    transl[f + 1:, 2] += 0.25  # every estimate after the first 25 cm deeper
    pose = np.zeros((n, 48))
    obs = np.arange(n) >= f
    stamps = np.arange(n) / 30.0
    cfg = MotionPriorConfig(approach_distance_m=0.1)
    _, t = KinematicCompletion(cfg).complete(obs, pose, transl, stamps_s=stamps)
    start = float(np.linalg.norm(t[0] - transl[f]))
    assert start <= 0.1 + 1e-9
    assert np.linalg.norm(t[:f] - transl[f], axis=1).max() <= start + 1e-6
    assert np.allclose(t[obs], transl[obs])
    # unbounded, uncapped, from the adjacent difference: the old fill's excursion
    old = replace(cfg, bound_leading=False, max_hand_speed_m_s=0.0, leading_velocity_frames=1)
    _, t_old = KinematicCompletion(old).complete(obs, pose, transl, stamps_s=stamps)
    assert np.linalg.norm(t_old[:f] - transl[f], axis=1).max() > 0.3
    # the speed cap alone: the fill's last step is at most 2 m/s at 30 fps
    _, t_cap = KinematicCompletion(replace(old, max_hand_speed_m_s=2.0)).complete(obs, pose, transl, stamps_s=stamps)
    assert np.linalg.norm(t_cap[f] - t_cap[f - 1]) <= 2.0 / 30.0 * 1.05
