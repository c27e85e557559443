"""``reisom info BAG``: the summary text/JSON and the error exit on bad files."""

from __future__ import annotations

import json

from test_io_bags import write_sample

from reisom_nodes.cli.main import main


def test_info_text_and_json(tmp_path, capsys):
    path = tmp_path / "s.mcap"
    write_sample(path)
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "Messages:          33" in out and "Duration:          0.233333331s" in out
    assert "Compression:       zstd" in out
    line = next(ln for ln in out.splitlines() if "/camera/color/image_raw" in ln)
    assert "sensor_msgs/msg/Image" in line and "Count:      8" in line and "30.00 Hz" in line
    assert main(["info", "--json", "--no-verify", str(path)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["message_count"] == 33 and info["start_ns"] == 1_000_000_000
    topics = {t["name"]: t for t in info["topics"]}
    assert topics["/tf"]["type"] == "tf2_msgs/msg/TFMessage" and topics["/tf"]["count"] == 8


def test_info_errors_exit_nonzero(tmp_path, capsys):
    assert main(["info", str(tmp_path / "missing.mcap")]) == 2
    assert "bag not found" in capsys.readouterr().err
    path = tmp_path / "s.mcap"
    write_sample(path)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:5000])
    assert main(["info", str(cut)]) == 2
    err = capsys.readouterr().err
    assert "truncated" in err and "cut.mcap" in err and "Traceback" not in err
