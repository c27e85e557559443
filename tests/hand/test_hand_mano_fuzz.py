"""The MANO loader against hostile files, each loaded in a worker process (a crash fails this test, not the
suite): every crafted case (tampered dtypes, out-of-bounds sparse/Select indices, huge shapes, wrong byte
counts, non-finite/complex/datetime values, deep nesting, code execution) is refused with an InputError naming
the file and the field; seeded random mutations of a valid official-structure pkl never crash, hang or escape
as a raw exception."""

from __future__ import annotations

import pytest

from reisom_core.bench.faults.pickle_mutants import crafted_cases, random_mutants
from reisom_core.bench.faults.probe import classify_files, counts

pytestmark = pytest.mark.slow

# the field each crafted case must be refused for (None: the file as a whole)
FIELD = {"dtype_fields_object_pointers": "v_template", "dtype_object_list_data": "v_template",
         "dtype_complex": "posedirs", "dtype_datetime": "hands_mean", "csc_index_out_of_bounds": "J_regressor",
         "csc_huge_shape_74GiB": "J_regressor", "select_index_out_of_bounds": "weights", "nan_values": "v_template",
         "inf_values": "posedirs", "faces_out_of_range": "'f'", "exec_os_system": "system"}


def test_crafted_pickles_are_refused_by_field(tmp_path):
    marker = tmp_path / "executed"
    cases = crafted_cases(marker)
    files = {}
    for i, (name, data) in enumerate(cases.items()):
        files[name] = tmp_path / f"case{i}" / "MANO_RIGHT.pkl"
        files[name].parent.mkdir()
        files[name].write_bytes(data)
    probes = classify_files(files, timeout_s=60)
    assert not marker.exists()  # no code in a pkl ever ran
    wrong = [(p.name, p.outcome, p.detail[:300]) for p in probes if p.outcome != "refused"]
    assert not wrong, wrong
    for p in probes:
        assert str(files[p.name]) in p.detail, (p.name, p.detail)
        if p.name in FIELD:
            assert FIELD[p.name] in p.detail, (p.name, p.detail)


def test_random_mutants_never_crash_hang_or_escape(tmp_path):
    mutants = random_mutants(40, seed=14)
    files = {}
    for i, (name, data) in enumerate(mutants.items()):
        files[name] = tmp_path / f"m{i}.pkl"
        files[name].write_bytes(data)
    probes = classify_files(files, timeout_s=60)
    c = counts(probes)
    bad = [(p.name, p.outcome, p.detail[:300]) for p in probes if p.outcome not in ("ok", "refused")]
    assert not bad, bad
    assert c["refused"] > 0 and c["ok"] + c["refused"] == len(mutants), c


def test_fake_modules_are_installed_only_inside_the_block():
    """The one sys.modules save/restore both fake-pkl writers use (fake_mano.write_fake_mano_pkl and the
    mutants' pickling): names absent before are removed, a module that was there is put back, also on error."""
    import sys
    import types

    from reisom_core.bench.faults.fake_mano import modules_installed

    before = types.ModuleType("reisom_test_before")
    sys.modules["reisom_test_before"] = before
    mods = {"reisom_test_before": types.ModuleType("x"), "reisom_test_new": types.ModuleType("y")}
    try:
        with pytest.raises(RuntimeError):
            with modules_installed(mods) as got:
                assert got is mods and sys.modules["reisom_test_new"] is mods["reisom_test_new"]
                assert sys.modules["reisom_test_before"] is mods["reisom_test_before"]
                raise RuntimeError("inside")
        assert "reisom_test_new" not in sys.modules and sys.modules["reisom_test_before"] is before
    finally:
        sys.modules.pop("reisom_test_before", None)
