"""Result .npz files are byte-reproducible: no time stamp inside, same arrays -> same bytes, read by np.load."""

from __future__ import annotations

import io
import zipfile

import numpy as np

from reisom_core.io.atomic import atomic_write_npz, npz_bytes


def test_same_arrays_give_same_bytes_and_load_back(tmp_path, monkeypatch):
    arrays = {"x": np.arange(6.0).reshape(2, 3), "side": np.array("right"), "n": np.int64(3),
              "m": np.ones((4, 4), np.float32), "ok": np.array([True, False])}
    first = npz_bytes(arrays)
    monkeypatch.setattr("time.time", lambda: 2_000_000_000.0)  # another moment of writing: np.savez would differ
    assert npz_bytes(arrays) == first
    assert npz_bytes(arrays, compressed=False) != first  # the option is honoured
    with np.load(io.BytesIO(first)) as z:
        assert z.files == list(arrays)
        for k, v in arrays.items():
            np.testing.assert_array_equal(z[k], v)
            assert z[k].dtype == np.asarray(v).dtype
    with zipfile.ZipFile(io.BytesIO(first)) as zf:
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
        assert all(i.compress_type == zipfile.ZIP_DEFLATED for i in zf.infolist())
    path = atomic_write_npz(tmp_path / "t.npz", **arrays)
    assert path.read_bytes() == first
