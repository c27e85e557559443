"""The interaction stage's quality, asserted on a margin over several synthetic sequences (seeds), never on one
sequence whose outcome can flip: against the same hand with the ground-truth wrist ("dagger"), reisom lowers the
hand-object intersection volume (IV) and penetration depth (ID) on average, and on most seeds.

Measured (12-frame box lift, 96x72, open hand, interaction/grasping 150 steps, SDF 32^3; seeds 0-5, profile
dexycb-mild; issue 13): IV sum ratio 0.37, ID 0.46 against the GT-wrist input, IV lower on 6 of 6 seeds (first
measured at 0.38 / 0.44 on the hand-error draws of before the hand estimator got its own random stream). It had
regressed to 1.36 / 1.05: a post-hoc Gaussian smoothing of the stage junction and of the whole output moved the
optimized interaction frames back into the object (and frame 0, which MRPE aligns on), outside the objective, and
the One-Euro filter, its paper beta read per m/s, cut the corners of these fast lifts by 2 cm so that the hand,
placed against the filtered object, penetrated the real one. At 30 steps (the graph tests' setting) the ratio was
1.24 over 8 seeds: too few steps to claim anything, so the graph tests check equality with the library instead."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from reisom_core import synth
from reisom_core.evaluation import evaluate_against_gt
from reisom_core.hand import load_hand_model
from reisom_core.optim import ReconstructConfig, reconstruct

pytestmark = pytest.mark.slow

SEEDS = range(6)
# Thresholds with room over the measured ratios (0.37, 0.46) for other CPUs / library versions.
MAX_IV_RATIO = 0.6
MAX_ID_RATIO = 0.7
MIN_IMPROVED = 3  # of 6
# The estimator errors these figures were measured with (the former `dexycb` preset, kept as `dexycb-mild` when
# `dexycb` was calibrated to the paper's much larger HaPTIC errors; docs/synth-calibration.md).
PROFILE = "dexycb-mild"


def test_interaction_stage_lowers_penetration_over_seeds():
    torch.set_num_threads(1)
    hand = load_hand_model("right", kind="open")
    cfg = ReconstructConfig()
    cfg.interaction.steps = 150
    cfg.grasping.steps = 150
    cfg.sdf_resolution = 32
    iv, iv_in, id_, id_in = [], [], [], []
    for seed in SEEDS:
        seq = synth.generate_sequence(synth.SynthConfig(object="box", frames=12, width=96, height=72, task="lift",
                                                        seed=seed, hand_model="open", profile=PROFILE),
                                      hand_model=hand)
        rows = evaluate_against_gt(seq.gt, seq.perception.hand, reconstruct(seq.perception, cfg, hand),
                                   hand_model=hand)
        iv.append(rows["reisom"]["iv_mean_cm3"])
        iv_in.append(rows["dagger"]["iv_mean_cm3"])
        id_.append(rows["reisom"]["id_mean_mm"])
        id_in.append(rows["dagger"]["id_mean_mm"])
    iv, iv_in, id_, id_in = map(np.asarray, (iv, iv_in, id_, id_in))
    print(f"\nIV reisom {np.round(iv, 3)} vs input {np.round(iv_in, 3)}; ID {np.round(id_, 2)} vs {np.round(id_in, 2)}")
    assert np.isfinite(iv).all() and np.isfinite(id_).all()
    assert iv.sum() < MAX_IV_RATIO * iv_in.sum(), (iv, iv_in)
    assert id_.sum() < MAX_ID_RATIO * id_in.sum(), (id_, id_in)
    assert int((iv < iv_in).sum()) >= MIN_IMPROVED, (iv, iv_in)
