"""The evidence gate: a clear contact offset passes, one inside its uncertainty or with too few frames does not."""

import numpy as np

from reisom_core.optim.config import EvidenceGateConfig
from reisom_core.optim.evidence import gate_contact_offset


def _pairs(rng, offset, frames, per_frame, scatter):
    frame = np.repeat(np.arange(frames), per_frame)
    d = offset[None] + rng.normal(scale=scatter, size=(frame.size, 3))
    return d, frame


def test_a_clear_offset_passes_whole():
    rng = np.random.default_rng(0)
    off = np.array([0.0, 0.0, 0.12])  # the estimator 12 cm off in depth, 20 frames agreeing within 5 mm
    d, f = _pairs(rng, off, 20, 5, 0.005)
    t = np.zeros((30, 3))
    g = gate_contact_offset(off, d, f, 30, t, t, EvidenceGateConfig())
    assert g.decision == "contacts" and g.weight > 0.95 and abs(g.applied_offset_m - 0.12) < 0.01
    assert g.frames_with_contacts == 20 and g.pairs == 100 and "applied" in g.reason
    assert set(g.as_dict()) >= {"decision", "weight", "offset_m", "sigma_m", "reason"}


def test_an_input_already_on_the_object_is_kept():
    rng = np.random.default_rng(1)
    off = np.array([0.002, 0.0, -0.002])  # 3 mm: within the contact model's resolution
    d, f = _pairs(rng, off, 20, 5, 0.01)
    t = np.zeros((30, 3))
    g = gate_contact_offset(off, d, f, 30, t, t, EvidenceGateConfig())
    assert g.decision == "input" and g.weight < 0.1


def test_a_noisy_object_track_and_few_frames_withhold_the_offset():
    rng = np.random.default_rng(2)
    off = np.array([0.0, 0.03, 0.0])
    d, f = _pairs(rng, off, 6, 3, 0.01)
    raw = rng.normal(scale=0.02, size=(30, 3))  # a track jittering by 2 cm
    g = gate_contact_offset(off, d, f, 30, raw, np.zeros((30, 3)), EvidenceGateConfig())
    assert g.sigma_track_m > 0.02 and g.weight < 0.5 and g.decision in ("partial", "input")
    few = gate_contact_offset(off, d[f < 2], f[f < 2], 30, np.zeros((30, 3)), np.zeros((30, 3)), EvidenceGateConfig())
    assert few.decision == "no contacts" and few.weight == 0.0
    off_gate = gate_contact_offset(off, d, f, 30, raw, np.zeros((30, 3)), EvidenceGateConfig(enabled=False))
    assert off_gate.decision == "off" and off_gate.weight == 1.0
