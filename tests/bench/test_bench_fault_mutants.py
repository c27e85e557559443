"""The bag mutants of the fault campaign (``reisom bench faults``) are what they say: the raw-bag faults that
must be refused up front are (frame plan), those meant for the perception stages pass the frame plan and change
only what they name, and the perception check flags an out-of-bounds value or a missing frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reisom_core import topics as T

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def synth(tmp_path_factory) -> tuple[Path, Path]:
    synth = pytest.importorskip("reisom_core.synth")
    out = tmp_path_factory.mktemp("synth")
    kw = dict(object="box", frames=12, width=96, height=72, task="lift", seed=2, hand_model="open")
    full, _ = synth.write_synth_dir(out / "full", synth.generate_sequence(synth.SynthConfig(**kw)))
    raw, _ = synth.write_synth_dir(out / "raw", synth.generate_sequence(synth.SynthConfig(**kw, raw_only=True)))
    return full, raw


def _depth(path: Path) -> list[np.ndarray]:
    from reisom_core.io import BagReader
    from reisom_core.io.convert.image import msg_to_array

    with BagReader(path) as reader:
        return [msg_to_array(m)[0] for _, _, m in reader.messages(T.DEPTH.name)]


def test_raw_mutants_reach_the_stages_or_are_refused_up_front(synth, tmp_path):
    from reisom_core.bench.faults.bag_mutants import mutate_raw_bag
    from reisom_core.errors import InputError
    from reisom_core.io.frame_plan import frame_plan

    _, raw = synth
    mutants = mutate_raw_bag(raw, tmp_path, 12, seed=0)
    assert len({m.name.split(" on ")[0].split(" frame")[0] for m in mutants}) >= 10  # every kind once
    clean = _depth(raw)
    for m in mutants[:6]:  # the faults for the stages come first: the frame plan lets them through
        assert m.expect in ("mask", "refuse"), m.name
        assert frame_plan(m.path).frames == 12, m.name
        if "depth" in m.name:
            changed = [i for i, (a, b) in enumerate(zip(clean, _depth(m.path)))
                       if not np.array_equal(a, b, equal_nan=True)]
            assert changed == (list(range(12)) if "every frame" in m.name else [int(m.name.split("frame ")[1])])
    for m in mutants[6:]:
        if m.expect == "refuse-or-same":
            continue
        with pytest.raises(InputError):  # broken stamps or a damaged file: refused before any node starts
            frame_plan(m.path)


def test_perception_check_flags_far_values_and_missing_frames(synth, tmp_path):
    from reisom_core.bench.faults.bag_mutants import _copy, _edit_msg, perception_in_bounds

    full, _ = synth
    assert perception_in_bounds(full, 12) == ""  # the synthetic perception topics are in bounds

    def far(m):
        m.pose.position.x = 1e30

    bad = tmp_path / "far.mcap"
    _copy(full, bad, lambda t, ty, i, raw, ns: [(_edit_msg(raw, ty, far) if (t, i) == (T.OBJECT_POSE.name, 3)
                                                else raw, ns)])
    assert "object pose" in perception_in_bounds(bad, 12) and "1e+30" in perception_in_bounds(bad, 12)
    short = tmp_path / "short.mcap"
    _copy(full, short, lambda t, ty, i, raw, ns: [] if (t, i) == (T.HAND_ESTIMATES.name, 5) else [(raw, ns)])
    assert perception_in_bounds(short, 12) == f"{T.HAND_ESTIMATES.name} has 11 messages for 12 frames"
