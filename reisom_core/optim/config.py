"""Configuration of the two-stage reconstruction (``reconstruct``): documented dataclasses, the paper's values as defaults.

Load with ``reisom_core.configio.load_yaml(ReconstructConfig, path, overrides)``; every field below is a YAML key
(nested sections by dataclass). Paper values: supplementary "Parameter Setting" and "Object pose processing".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from reisom_core.errors import ConfigError
from reisom_core.geometry.camera_track import CameraTrackConfig
from reisom_core.quality import QualityConfig


@dataclass
class StageSplitConfig:
    """Grasp-frame detection from the object trajectory (paper 3.3.1). The paper gives no threshold values.

    A frame-to-frame change counts as motion when the object centre moves more than ``eps_o_m`` or turns more
    than ``eps_r_rad``; ``m`` consecutive moving changes are required (chosen: 5 mm, 2 deg, 3 frames, above the
    jitter of a pose tracker at rest and below any real lift at 15-30 fps).
    """

    eps_o_m: float = 0.005  # translational threshold epsilon_o (metres per frame)
    eps_r_rad: float = math.radians(2.0)  # rotational threshold epsilon_r (radians per frame)
    m: int = 3  # consecutive frames the change must exceed the thresholds
    # onset refinement (not in the paper): from the detected t*, step back while frame t* is already away from
    # where the object rested just before it (position more than ``onset_eps_o_m`` from the median of the
    # ``onset_window`` previous frames, or rotation more than ``onset_eps_r_rad`` from their mean), at most
    # ``onset_backtrack_frames`` frames (0 = off, the paper's rule). The per-frame thresholds sit above the
    # tracker's jitter, so an accelerating lift crossed them 5-6 frames after it began on the synthetic data.
    onset_backtrack_frames: int = 8
    # lost object poses (not in the paper): when the object moved by more than m times the per-frame thresholds
    # across a run of lost poses, the grasp frame is at most the last valid frame before that run (linear
    # interpolation over the gap spreads the lift below the per-frame thresholds, so without this rule a lift
    # during a long loss of track is detected only where the track resumes)
    gap_rule: bool = True
    onset_window: int = 5
    onset_eps_o_m: float = 0.002
    onset_eps_r_rad: float = math.radians(1.5)
    # rotations measured by what they do to the object's surface (not in the paper; stage_split.SurfaceRotation):
    # "surface" = the angle times the share of its points' motion that leaves the surface (0 about a symmetry
    # axis, which no image shows and a tracker's estimate jitters about), "angle" = the paper's rotation angle;
    # applies to every rotation test here (the per-frame rule, the onset refinement, the lost-pose gap rule)
    rotation_change: Literal["angle", "surface"] = "surface"
    surface_points: int = 300  # farthest-point samples of the object's vertices for "surface"


@dataclass
class OneEuroConfig:
    """One-Euro filter of the object trajectory after the grasp frame (supplementary "Object pose processing").

    The paper's "sampling interval Delta t = 15" is read as a sampling rate of 15 Hz, i.e. Delta t = 1/15 s per
    frame: with Delta t = 15 s literally, alpha(f_min=1.5) = 0.993 and the filter would do nothing. By default the
    per-frame interval is this fixed value (``dt_source: fixed``) as in the paper; ``stamps`` uses the sequence's
    time stamps instead.

    The paper's "beta = 0.01" has no unit; the cutoff is f_c = f_min + beta |speed|. It is read per mm/s and per
    degree/s (positions in millimetres, angles in degrees), i.e. ``beta`` = 10 s/m and ``beta_rotation`` = 0.573
    s/rad here (SI inside). Read per m/s, the speed term stays below 0.01 Hz at any hand speed against f_min = 1.5
    Hz: the filter has no speed adaptation left, a fixed low-pass that on a fast lift moved the processed object 2
    cm from the tracked one (issue 13: 12-frame box lifts, 30-40 mm/frame; the hand, placed against that
    trajectory, then penetrated the real object).
    """

    enabled: bool = True
    f_min: float = 1.5  # minimum cutoff frequency (Hz)
    f_d: float = 1.0  # derivative cutoff frequency (Hz)
    beta: float = 10.0  # speed coefficient of the translation (s/m): the paper's 0.01 per mm/s
    beta_rotation: float = 0.01 * 180.0 / math.pi  # of the rotation (s/rad): the paper's 0.01 per degree/s
    rate_hz: float = 15.0  # the paper's "Delta t = 15": 15 samples per second
    dt_source: Literal["fixed", "stamps"] = "fixed"
    # filter forward, then the result backward in time (offline, cancels the causal filter's lag; not in the
    # paper, which runs the recursion once: set false for the paper's causal filter)
    zero_phase: bool = True
    # the filter's state at t*: "stationary" (the stationary mean pose, so the processed trajectory is continuous at
    # the grasp) or "tracked" (the supplementary's o^_{t*} = o_{t*}: the tracked pose at t*). Where t* comes late,
    # the object has moved before it, and from the stationary pose the filtered track first catches up with it;
    # the hand the interaction stage carries by that track then jerks. Measured, not the default (docs/accuracy.md,
    # issue 13 seventh wave): "tracked" removed that jerk where t* came late, but where t* came early (the object
    # still at rest) the tracked pose's noise moved every interaction frame (MRPE x1.04 -> x1.11 on a fresh hoi4d
    # sequence). Frame t* keeps the stationary pose either way
    start: Literal["stationary", "tracked"] = "stationary"


@dataclass
class LossTermsConfig:
    """Which loss terms are on (Table 1 ablation rows); a term that is off is not computed."""

    con: bool = True
    sdf: bool = True
    sm: bool = True
    reg: bool = True


@dataclass
class EarlyStopConfig:
    """Stop an Adam run when the total loss has not improved by ``rel_tol`` (relative) for ``patience`` steps.

    ``enabled: false`` runs the full step budget (the paper's setting). The check runs every ``check_every``
    steps on the best loss seen; ``min_steps`` are always run.
    """

    enabled: bool = True
    rel_tol: float = 1e-4
    patience: int = 60
    min_steps: int = 100
    check_every: int = 10
    lr_decay: float = 0.5  # on a plateau: restart from the best point with lr * lr_decay ...
    max_lr_decays: int = 0  # ... at most this many times before stopping (0: stop at the first plateau)


@dataclass
class ContactConfig:
    """Contact matching (paper 3.3.2, Fig. 3).

    ``side_rule``: which ray hit (first or last) a candidate is matched to. ``paper`` is the rule as printed:
    the first hit when the hand vertex normal faces the camera (normal z < 0 in the camera frame), the last hit
    when it faces away (z > 0). ``geometric`` is the opposite assignment, which is what a touching pair
    satisfies with outward hand normals: a hand vertex pressed on the object's near surface faces away from the
    camera (its outward normal points into the object, z > 0) and belongs to the first hit; a finger pad behind
    the object faces the camera (z < 0) and belongs to the last hit. ``normals`` (default) picks the hit whose
    object face normal is most opposite the hand normal: ``geometric`` for faces across the ray, and right for
    grazing contacts too. See the module docstring of ``contacts``.
    """

    side_rule: Literal["normals", "geometric", "paper"] = "normals"
    rematch_contacts: bool = False  # recompute the pairs during the interaction stage
    rematch_every: int = 500  # steps between re-matchings when rematch_contacts is on
    max_pair_distance_m: float = 0.15  # drop pairs whose initial 3D distance exceeds this (gross mismatches)
    # drop pairs whose depth offset along the ray differs from their frame's median by more than this (m);
    # a depth error of the hand moves all pairs of a frame alike (not in the paper; 0 = off)
    consensus_m: float = 0.02
    # with interaction.contact_init_mode "global": a first matching keeps pairs up to this distance (m), their
    # geometric-median offset moves the whole interaction stage, and the pairs are then matched again with
    # max_pair_distance_m around the moved hand (a hand estimate 20+ cm off in depth kept ~3 pairs per frame
    # under the 0.15 m filter; not in the paper; <= max_pair_distance_m = off)
    init_pair_distance_m: float = 0.4
    # contacts only on frames whose object pose the tracker gave (not in the paper): on a frame whose pose was
    # lost, the object is where fill_invalid_poses interpolated it, and a pair there says where that guess is,
    # not where the hand is (issue 13: contacts pulled a hand onto an object interpolated over most of a
    # sequence). Measured, not the default (docs/accuracy.md, issue 13 sixth wave): it fixed that case but made
    # others with shorter losses worse (the frames left without pairs are then moved by L_sdf and the
    # smoothness alone); false (default) = every frame's pairs count
    tracked_poses_only: bool = False


@dataclass
class InteractionConfig:
    """Interaction-stage optimization (paper 3.3.2): lambda1 L_con + lambda2 L_sdf + lambda3 L_sm + lambda4 L_reg."""

    lambda_con: float = 2.0  # lambda1
    lambda_sdf: float = 5.0  # lambda2
    lambda_sm: float = 1.0  # lambda3
    lambda_reg: float = 5.0  # lambda4
    steps: int = 8000
    lr: float = 5e-3  # Adam learning rate
    losses: LossTermsConfig = field(default_factory=LossTermsConfig)
    translation_only: bool = False  # Table 1 row 2: optimize the translation only, the pose stays the estimate's
    # start each frame from the translation that best closes its contact pairs (translation-only minimiser of
    # sum |v - o|, frames without pairs interpolated), then optimize everything: without it the first Adam
    # steps push a hand that starts inside the object out along the SDF gradient (the surface normal) instead
    # of back along the camera ray, and hundreds of steps go into undoing that (not in the paper)
    contact_init: bool = True
    contact_init_smoothing_frames: float = 2.0  # Gaussian sigma (frames) over the per-frame initial offsets
    # "global" (default): one sequence-level offset, the geometric median of o - v over all frames' pairs (the
    # estimator's depth error moves every frame alike; per-frame medians of 2-5 changing pairs jump and made the
    # result jerky); "per_frame": per-frame medians smoothed with contact_init_smoothing_frames (not in the paper)
    contact_init_mode: Literal["global", "per_frame"] = "global"
    # temporal parametrisation of the per-frame corrections (not in the paper, which optimizes every frame's 48 +
    # 3 parameters freely): pose and translation = initialisation + the first ``temporal_basis`` orthonormal DCT
    # cosines over the interaction frames times optimized coefficients + a per-frame residual r (optimized as
    # residual_step_scale * r': Adam moves every parameter by about lr per step whatever its gradient, so the
    # scale sets the residual's step against the coefficients') with the extra loss term
    # lambda_residual * L_res, L_res = residual_curvature_weight mean_t |r_{t+1} - 2 r_t + r_{t-1}|^2
    # + residual_magnitude_weight mean_t |r_t|^2 (losses.residual_loss; m and rad; 0 = no residual). The hand
    # moves rigidly with the object while grasped, so the correction of the estimate is slow; free per-frame
    # parameters let each frame's few contact pairs pull it on its own (jerk tens of times the input's on the
    # synthetic DexYCB-like suite). 0 = the paper's free parameters.
    temporal_basis: int = 6
    lambda_residual: float = 1.0
    residual_curvature_weight: float = 1e4  # of L_res: second differences of the residual (per m^2 / rad^2)
    residual_magnitude_weight: float = 1e2  # of L_res: the residual's size
    residual_step_scale: float = 1.0
    # smooth the initial global rotation and translation of the hand relative to the (processed) object
    # trajectory over the interaction frames with a Gaussian of this sigma (frames) before optimizing: the
    # grasped hand moves rigidly with the object (not in the paper; 0 = off)
    object_frame_sigma_frames: float = 3.0
    # the same smoothing of the initial finger articulation (the 15 finger joints' rotations, Gaussian over the
    # observed interaction frames, sigma in frames): the grasped hand's fingers hold their grip, and the
    # optimization's smooth temporal correction cannot take the estimator's frame-to-frame finger noise out of
    # its start (not in the paper; 0 = the estimator's articulation)
    finger_sigma_frames: float = 0.0
    # L_sdf moves the hand's translation (true: the paper's L_sdf) or only its pose (false:
    # losses.sdf_loss_pose_led: the pose removes penetration, the translation may only not add any against the
    # stage's start). Measured, not the default (docs/accuracy.md, issue 13 sixth wave): on real DexYCB views false
    # moved the hand less, but with reg_translation_weight it bent the fingers (MPJPE up by millimetres) where the
    # penetration came from the object's pose or the hand's shape
    sdf_moves_translation: bool = True
    # L_reg also holds the translation to the stage's start (the estimate moved by the evidence gate's share of
    # the contact offset), weight per metre against a radian of pose, as the grasping stage's
    # ``reg_translation_weight`` (0 = the paper's L_reg, on the pose alone). Without it the translation is the
    # objective's one unpriced change: any penetration, also one the fingers' articulation or the hand's shape
    # causes, is removed by moving the whole hand (a pose change costs lambda4 per radian, a translation nothing),
    # and Adam moves every parameter about lr per step whatever the size of its gradient, so weak pulls (L_sm,
    # a few contact pairs) move it too (issue 13: on real views whose estimated wrist was within millimetres of the
    # truth in the interaction frames, the stage moved it by centimetres). With the weight, the unsquared norm makes the
    # translation move only where the other terms pull a frame harder than lambda4 x this weight (the SDF: about
    # this many vertices' worth of penetration, sdf_vertex_normaliser). Measured, not the default (docs/accuracy.md,
    # issue 13 sixth wave): 10 moved the real views' hands less, but left synthetic hands estimated too deep
    # inside the object (IV above the input's)
    reg_translation_weight: float = 0.0
    early_stop: EarlyStopConfig = field(default_factory=EarlyStopConfig)


@dataclass
class GraspingConfig:
    """Grasping-stage optimization (paper 3.3.3): lambda5 L_sdf + lambda6 L_sm + lambda7 L_reg.

    ``reg_translation``: L_reg also anchors the translation to the aligned/completed initialization (weight
    ``reg_translation_weight`` per metre against a radian of pose). The paper's L_reg names the pose only; with
    nothing holding the translation, the first-difference smoothness term alone would pull the whole approach
    onto the grasp position.
    """

    # grasp-frame alignment: "paper" shifts the approach so frame t* lands on the optimized frame t*+1,
    # tau[0:t*] += tau*[t*+1] - tau^[t*] (the printed equation; it also adds the hand's motion between t* and
    # t*+1); "correction" carries the interaction stage's correction at t*+1 to the approach,
    # tau[0:t*] += tau*[t*+1] - tau^[t*+1] (the estimator's depth error at the grasp, without that motion)
    # (the default, issue 13: with "paper" an early t* carried one frame of the approach's motion, a few cm, into
    # every approach frame); "median" carries the stage's sequence-level correction, the median over the observed
    # interaction frames of tau* - tau^ (grasping.alignment_reference). Measured, not the default (docs/accuracy.md,
    # issue 13 sixth wave): on real DexYCB views the stage's change at t*+1 differed from the rest of the stage by
    # centimetres (the end of the object-relative smoothing window and of the temporal basis), and "median" made the
    # views that came out worse than their input better; on the synthetic suite, whose estimator error drifts along
    # the ray, the correction at the grasp is the better estimate of the approach's error near it, and "median"
    # made more than half of the sequences worse
    alignment: Literal["paper", "correction", "median"] = "correction"
    lambda_sdf: float = 2.0  # lambda5
    lambda_sm: float = 1.0  # lambda6
    lambda_reg: float = 5.0  # lambda7
    steps: int = 2000
    lr: float = 1e-2
    losses: LossTermsConfig = field(default_factory=lambda: LossTermsConfig(con=False))
    reg_translation: bool = True
    reg_translation_weight: float = 10.0
    # skip Adam when the start is already a minimum to first order (grasping.start_is_stationary: in every frame
    # the gradient of lambda5 L_sdf + lambda6 L_sm is within L_reg's slope at the start); the result is the start,
    # as Adam's would be (not in the paper; false = always run)
    skip_stationary_start: bool = True
    early_stop: EarlyStopConfig = field(default_factory=EarlyStopConfig)


@dataclass
class LossShapeConfig:
    """Normalisations of the loss terms shared by both stages (see ``losses``).

    ``sdf_vertex_normaliser``: L_sdf is the paper's sum over hand vertices of the penetration depth, rescaled by
    ``sdf_vertex_normaliser / V`` so the open hand (more vertices) and MANO (778) weigh the same.
    ``eps``: added under square roots so norms of zero differences have a gradient.
    """

    sdf_vertex_normaliser: float = 778.0
    eps: float = 1e-9
    # L_sm: the frame the interaction stage measures changes in ("scene": the paper's reading; "object": the
    # hand relative to the moving object) and the difference order (1: the paper's frame-to-frame change,
    # which pulls a moving hand towards standing still; 2: second differences, penalising jitter but not
    # steady motion). Defaults "scene" + 2: on the synthetic DexYCB-like benchmark they gave the lowest jerk
    # (JM 8 vs 16 for scene/1 and 36 for object/1) at equal MRPE and IV.
    sm_frame: Literal["object", "scene"] = "scene"
    sm_order: int = 2


@dataclass
class EgoAlloConfig:
    """The EgoAllo motion prior (brentyi/egoallo): where its code and weights are, and how it is conditioned.

    The head (central pupil frame) trajectory it is guided by is synthesised from the camera trajectory, turned
    about world z toward the grasping hand by at most ``max_turn_deg`` (paper supplementary, "Application of
    EgoAllo"). EgoAllo needs Python >= 3.12, JAX and the SMPL-H model; nothing is downloaded at run time.
    """

    repo_dir: str | None = None  # a git clone of brentyi/egoallo, added to sys.path
    checkpoint_dir: str | None = None  # EgoAllo's denoiser checkpoint folder
    smplh_path: str | None = None  # smplh/neutral/model.npz
    max_turn_deg: float = 30.0
    guidance_mode: str = "hamer_wrist"
    device: str = "cuda"


@dataclass
class MotionPriorConfig:
    """Completion of frames without a hand observation (paper 3.3.3, "Motion completion").

    ``kind``: ``kinematic`` (per-joint slerp + minimum-jerk translation, reisom_core.optim.motion_prior) or
    ``egoallo`` (reisom_core.optim.motion_prior_egoallo, configured by ``egoallo``; raises ModelUnavailableError
    naming what to install where it is not installed). The one configuration of the motion prior: ``kind`` picks
    it for ``reisom reconstruct`` (``--set motion_prior.kind=egoallo``).
    Leading unobserved frames start from a prescribed initial pose: the first observed pose with the fingers
    relaxed by ``relax_fingers`` (0 = as observed, 1 = flat hand), ``approach_distance_m`` back along the
    approach direction (the direction of the first observed motion, else the camera ray), reaching the first
    observation with a minimum-jerk profile. ``approach_distance_m: 0`` holds the first observation.
    """

    kind: Literal["kinematic", "egoallo"] = "kinematic"
    # the farthest the prescribed start is set back (m): with extrapolate_speed the first observed speed times
    # the leading frames, at most this. A hand entering the view has come from outside it, tens of centimetres
    # away; the leading fill stays within the start's distance of the first estimate (bound_leading)
    approach_distance_m: float = 0.30
    relax_fingers: float = 0.3
    # the leading frames start back along the approach at the first observed speed times their count, capped by
    # approach_distance_m (a hand detected a frame late was a few mm back, not 10 cm; frames the hand is visible
    # in are completed from what the images say, not from a prior); false = always approach_distance_m
    extrapolate_speed: bool = True
    # the velocity at a gap's keyframe (where the completion meets the observations, its end velocity): the
    # least-squares slope over the observed frames among the keyframe and the next ``velocity_frames`` frames
    # beyond it (1 = the difference to the adjacent frame; motion_prior.keyframe_velocity). Measured, not the
    # default: 5 frames keep one noisy estimate next to a gap from setting the fill's end velocity, which the
    # minimum-jerk curve multiplies by the gap's length, but on a smooth, slowing approach the one-sided slope
    # lags the velocity at the first estimate; neither choice was better on every sequence measured
    # (docs/accuracy.md)
    velocity_frames: int = 1
    # the same for the leading fill's end velocity (the first estimate's): the slope over it and the next
    # ``leading_velocity_frames`` observed frames. The fill is bounded by its start's distance (bound_leading),
    # so a slope that lags a slowing approach shortens the fill a little, while one noisy estimate next to the
    # first (the adjacent difference) swung it; the estimates the observations around them contradict are
    # rejected before (ReconstructConfig.hand_outliers)
    leading_velocity_frames: int = 5
    # leading frames: "approach" = from the prescribed initial pose (above), "hold" = the first observed
    # translation held (the pose still goes from the relaxed fingers to the first observation)
    leading: Literal["approach", "hold"] = "approach"
    # the fastest a hand is taken to move (m/s): every keyframe velocity of the completion is shortened to it (a
    # one-frame depth jump of a monocular estimate reads as metres per second, which the minimum-jerk curve would
    # multiply by the gap's length); a reaching hand peaks near 1-2 m/s. Needs the frames' stamps; <= 0 = no cap
    max_hand_speed_m_s: float = 2.0
    # the leading fill never farther from the first observation than its prescribed start (its end velocity is
    # shortened until it is): what the observations support is the approach from the start, not the excursion an
    # end velocity times the fill's length adds; false = the unbounded minimum-jerk curve
    bound_leading: bool = True
    egoallo: EgoAlloConfig = field(default_factory=EgoAlloConfig)


@dataclass
class HandOutlierConfig:
    """Hand observations whose translation the observations around them contradict (not in the paper;
    reisom_core.optim.hand_outliers): completed like missed frames instead of used as observed.

    Each observed frame's translation is compared with the Theil-Sen line of up to ``neighbour_frames`` observed
    frames on each side within ``window_frames`` frames (one side at the ends of the track); it is rejected when
    the distance exceeds max(``floor_m``, ``z`` x the sequence's robust scatter of those distances, what an
    acceleration of ``max_acceleration_m_s2`` puts between the frame and that line: optim.hand_outliers).
    ``max_acceleration_m_s2``: an upper bound on a hand's acceleration, not a typical one: a reach 0.3 m in
    0.5 s (minimum jerk) peaks at 7 m/s^2, a fast 0.5 m in 0.35 s at 24, and a hand entering the view at 2 m/s stops
    at 10-16 m/s^2 (the synthetic presets' entries); a bound at a typical peak (15) rejected such first frames as
    outliers. ``floor_m``: the least
    departure counted (a bad frame is centimetres off, jitter millimetres); ``z``: the estimator's own jitter
    scales the test, so a jittery track needs a larger departure. At most ``max_fraction`` of the observed frames are rejected (the largest
    first), none with fewer than ``min_observed`` observed frames. ``enabled: false`` uses every estimate.
    """

    enabled: bool = True
    neighbour_frames: int = 3
    window_frames: int = 6
    floor_m: float = 0.05
    max_acceleration_m_s2: float = 30.0
    z: float = 5.0
    max_fraction: float = 0.2
    min_observed: int = 6


@dataclass
class WorldFrameConfig:
    """The output world frame: object-centred, z up = support-plane normal (supplementary, "Application of Egoallo").

    The plane is fitted (RANSAC) to the scene cloud; its normal is turned to agree with the camera's up vector
    (image -y) of the first frame, and used only when within ``max_tilt_deg`` of it (a camera looking down 60 deg
    sees the table 60 deg from its up vector; a wall is ~90); otherwise, or without a
    cloud, the camera's up vector is z (a warning says so).
    """

    use_scene_plane: bool = True
    use_resting_plane: bool = True  # no scene cloud (RGB-only): the plane the object rests on at frame 0
    max_tilt_deg: float = 75.0
    ransac_threshold_m: float = 0.01


@dataclass
class EvidenceGateConfig:
    """How far the contact evidence may move the estimated hand (not in the paper; reisom_core.optim.evidence).

    The interaction stage's main correction is one sequence-level offset (the geometric median over all contact
    pairs of object point - hand vertex). It is applied with the weight w = |d|^2 / (|d|^2 + (z sigma)^2), sigma
    = sqrt(sigma_pairs^2 + sigma_track^2 + floor_m^2): sigma_pairs the scatter of the per-frame offsets over the
    frames with contacts / sqrt(their count), sigma_track the object track's noise (raw against processed
    poses). An offset within its own uncertainty (an input already consistent with the object, few or
    disagreeing contacts, a noisy track) moves the hand little; a clear one moves it fully. With fewer than
    ``min_frames_with_contacts`` frames with pairs the offset is not applied. ``enabled: false`` = w = 1 always.
    """

    enabled: bool = True
    z: float = 2.0
    floor_m: float = 0.005  # the contact model's own resolution (skin vs surface, mesh error), metres
    frame_floor_m: float = 0.02  # the least scatter of one frame's offset (a few pairs on a smoothed mesh)
    min_frames_with_contacts: int = 3
    # grasp onset confirmed by contact: t* moves later when the hand touches the object (a frame's contact offset
    # within onset_contact_m of the next frames', in onset_frames consecutive observed frames) only from 2 to
    # onset_max_shift_frames frames after t*+1 (a tracker's jitter read as the object moving); 0 frames = off
    onset_contact_m: float = 0.02
    onset_frames: int = 3
    onset_max_shift_frames: int = 12
    # the surface check (reisom_core.optim.surface_check): the offset is applied at most as far as it brings the
    # hand closer to the object's surface (median over the observed interaction frames of the deepest / nearest
    # vertex's |signed distance|, within surface_tol_m of the best of surface_fractions); L_con is weighed by the
    # applied fraction too, so the optimization does not re-apply what was withheld. Off by default: on the
    # optimizer tests' six box lifts (dexycb-mild) it raised the IV ratio against the GT-wrist input from 0.39 to
    # 0.60 at equal MRPE (the median surface distance left hands inside the object in some frames); true = on
    surface_check: bool = False
    surface_tol_m: float = 0.002
    surface_fractions: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    scale_contact_loss: bool = True
    # the interaction stage's own global translation (the mean over the observed frames of optimized - start,
    # which L_con makes close the withheld offset anyway: the objective holds no translation) applied to the same
    # fraction w, as far as taking it back adds no penetration (acceptance.penetration_tol_m); false = kept whole
    limit_optimized_offset: bool = True
    # the release (optim.release.detect_release): trailing interaction frames whose observed hand is farther
    # than release_gap_m from the object at every depth within release_reach_m along its camera ray (in at least
    # release_min_frames observed frames) get the estimator's hand moved by the held frames' (median) correction;
    # release_gap_m 0 = off
    release_gap_m: float = 0.03
    release_min_frames: int = 3
    release_reach_m: float = 0.4
    release_step_m: float = 0.01
    release_blend_frames: int = 3  # the change to the released hand is blended in over these frames before it
    # the blend's weight over those frames: "linear" (a ramp: its two kinks are steps of the velocity, jerk spikes)
    # or "min_jerk" (10 s^3 - 15 s^4 + 6 s^5: velocity and acceleration continuous at both ends)
    release_blend_shape: Literal["linear", "min_jerk"] = "min_jerk"


@dataclass
class AcceptanceConfig:
    """Per-stage acceptance of the optimized result against its input (not in the paper; optim.acceptance).

    After each stage the terms that can be checked without ground truth are computed on the input and on the
    optimized result: penetration (deepest hand vertex inside the object, mean over frames), the contact gap (the
    interaction stage: nearest hand vertex to the object surface, mean over frames) and the joints' jerk. The
    result is kept when none is worse than the input's by more than its tolerance; otherwise the stage falls
    back along the line to the input, to the largest ``fallback_steps`` fraction that passes (0: the input).
    Tolerances: ``penetration_tol_m`` / ``contact_gap_tol_m`` the contact model's resolution (the SDF grid and
    a fingertip pad's give), jerk: ``jerk_rel_tol`` relative plus ``jerk_abs_tol`` absolute. ``enabled: false`` keeps every optimized result (the
    decisions are still recorded).
    """

    enabled: bool = True
    penetration_tol_m: float = 0.001
    contact_gap_tol_m: float = 0.001
    jerk_rel_tol: float = 0.0
    # added to the relative one, in the jerk's own unit (m per frame^3): a stage that removes penetration is not
    # discarded for a rise of a few per cent (issue 13: with 0 % a 0.9 % rise discarded it). 1e-5 m/frame^3 =
    # 0.27 m/s^3 at 30 fps, 0.027 in the JM metric's unit of 10 m/s^3, against stage jerks of 2e-4 - 9e-4
    # (0.2 mm/frame^3 doubled JM on a mild sequence)
    jerk_abs_tol: float = 1e-5
    fallback_steps: tuple[float, ...] = (0.75, 0.5, 0.25)


@dataclass
class ReconstructConfig:
    """Everything ``reisom_core.optim.reconstruct`` needs; defaults reproduce the paper's setting."""

    # the scene stage's camera track before the stages: snapped when static, smoothed on SE(3) when moving (not in
    # the paper; reisom_core.geometry.camera_track)
    camera_track: CameraTrackConfig = field(default_factory=CameraTrackConfig)
    stage_split: StageSplitConfig = field(default_factory=StageSplitConfig)
    one_euro: OneEuroConfig = field(default_factory=OneEuroConfig)
    contacts: ContactConfig = field(default_factory=ContactConfig)
    interaction: InteractionConfig = field(default_factory=InteractionConfig)
    grasping: GraspingConfig = field(default_factory=GraspingConfig)
    loss_shape: LossShapeConfig = field(default_factory=LossShapeConfig)
    motion_prior: MotionPriorConfig = field(default_factory=MotionPriorConfig)
    # hand estimates whose translation the observations around them contradict, completed like missed frames (not
    # in the paper; reisom_core.optim.hand_outliers)
    hand_outliers: HandOutlierConfig = field(default_factory=HandOutlierConfig)
    world: WorldFrameConfig = field(default_factory=WorldFrameConfig)
    evidence: EvidenceGateConfig = field(default_factory=EvidenceGateConfig)
    acceptance: AcceptanceConfig = field(default_factory=AcceptanceConfig)
    # express the observed hand relative to the raw object pose of its frame (hand and object come from the same
    # image, so the camera-pose estimate's jitter cancels) and carry it by the processed object trajectory (the
    # stationary mean before t*, the One-Euro-smoothed one after), with a light Gaussian smoothing of its global
    # rotation and translation (sigma in frames, 0 = none). Not in the paper, which maps the observation by the
    # camera trajectory. Off by default: it removes the camera estimate's jitter from the approach, but the
    # tracker's rotation noise, amplified by the approaching hand's distance from the object, and the One-Euro
    # lag at the grasp moved the anchor of the grasping stage (about 3x the MRPE on a synthetic DexYCB-like case)
    object_relative_hand: bool = False
    object_relative_sigma_frames: float = 1.0
    # the grasping and the interaction stage are optimized apart and meet at t*/t*+1 with a step (the approach
    # the estimator's, shifted by one correction, the interaction frames the processed object trajectory's); the
    # third difference turns it into a jerk spike. The step (what the two sides' quadratic continuations miss) is
    # taken out of this many approach frames before t*+1 with a minimum-jerk weight; the interaction frames, which
    # the contacts placed, are kept (continuity.close_junction; the translation, scene frame): no frame moves by
    # more than the step. The pose is left alone: on real DexYCB views taking its step out too made MPJPE worse
    # (the fingers close fast into the grasp, so their quadratic continuations miss by more than any step).
    # Not in the paper; 0 = off (docs/accuracy.md, issue 13 seventh wave)
    junction_bridge_frames: int = 4
    sdf_resolution: int = 64  # grid points per axis of the object SDF grid (geometry.sdf.SdfGrid)
    sdf_padding_m: float = 0.03  # margin around the object's bounding box covered by the grid
    # L_sdf on all hand vertices (0, the paper) or on this many spread over the surface (farthest-point sampling
    # on the rest mesh) plus the contact candidates: e.g. 778 (MANO's count) makes the open hand (2540 vertices)
    # ~2x faster per step, but lets faces between the sampled vertices penetrate (synthetic 52-frame DexYCB-like
    # sequence: IV mean 0.73 cm3 with 778 vs 0.34 with all, at equal MRPE)
    sdf_hand_vertices: int = 0
    device: str = "cpu"  # torch device of the optimization
    dtype: Literal["float32", "float64"] = "float32"
    # torch intra-op threads during the optimization; 0 keeps torch's setting. Default 1: the problem is small
    # (batched over frames, a few thousand vertices) and on a 2-core machine OpenMP threads contending with
    # anything else busy (the ROS executor, perception nodes) made one reconstruction 8x slower (bags/sample.mcap
    # through `reisom reconstruct`: interaction stage 96 s with torch's 2 threads, 5.6 s with 1).
    num_threads: int = 1
    # quality gates applied by `reisom reconstruct` to the finished result (reisom_core.quality; not used by
    # reconstruct() itself): below them the run exits with code 3 unless --accept-poor
    quality: QualityConfig = field(default_factory=QualityConfig)

    def __post_init__(self) -> None:
        if self.stage_split.m < 1:
            raise ConfigError(f"stage_split.m must be >= 1, got {self.stage_split.m}")
        for name, st in (("interaction", self.interaction), ("grasping", self.grasping)):
            if st.steps < 0:
                raise ConfigError(f"{name}.steps must be >= 0, got {st.steps}")
            if st.lr <= 0:
                raise ConfigError(f"{name}.lr must be > 0, got {st.lr}")
        if self.interaction.temporal_basis < 0 or self.interaction.lambda_residual < 0:
            raise ConfigError("interaction.temporal_basis and interaction.lambda_residual must be >= 0, got "
                              f"{self.interaction.temporal_basis}, {self.interaction.lambda_residual}")
        if self.sdf_resolution < 8:
            raise ConfigError(f"sdf_resolution must be >= 8, got {self.sdf_resolution}")
        if self.one_euro.rate_hz <= 0:
            raise ConfigError(f"one_euro.rate_hz must be > 0, got {self.one_euro.rate_hz}")

    def full_budget(self) -> "ReconstructConfig":
        """A copy with early stopping off in both stages: the paper's full 8000 + 2000 steps."""
        import copy

        cfg = copy.deepcopy(self)
        cfg.interaction.early_stop.enabled = False
        cfg.grasping.early_stop.enabled = False
        return cfg
