"""``reisom launch GRAPH.yaml`` starts one process per node and Ctrl-C stops them cleanly: the recorder in the
graph writes what the player in the graph published."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ros_helpers import children, wait_for

pytestmark = pytest.mark.ros


def test_launch_graph_and_ctrl_c(tmp_path, ros_domain_id):
    from reisom_core.io import BagReader, BagWriter, convert

    bag, out = tmp_path / "in.mcap", tmp_path / "rec.mcap"
    with BagWriter(bag) as writer:
        for i in range(20):
            ns = 1_000_000_000 + i * 20_000_000
            writer.add("/camera/color/camera_info", "sensor_msgs/msg/CameraInfo",
                       convert.intrinsics_to_msg(__import__("reisom_core.types", fromlist=["x"]).CameraIntrinsics(
                           100.0, 100.0, 16.0, 12.0, 32, 24), ns), ns)
            writer.add("/reisom/object/pose", "geometry_msgs/msg/PoseStamped",
                       convert.T_to_pose_stamped(np.eye(4), ns, "camera_color_optical_frame"), ns)
    graph = tmp_path / "graph.yaml"
    graph.write_text(f"""mode: processes
domain_id: {ros_domain_id}
nodes:
  - kind: recorder
    parameters: {{output: "{out}", topics: ["/camera/color/camera_info", "/reisom/object/pose"], offline: true,
                  stamp_source: header}}
  - kind: player
    parameters: {{bag: "{bag}", rate: 0.0, offline: true,
                  wait_for_subscribers: ["/camera/color/camera_info=1", "/reisom/object/pose=1"]}}
""")
    proc = subprocess.Popen([sys.executable, "-m", "reisom_nodes.cli.main", "launch", str(graph)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, stdin=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        seen: set[int] = set()

        def player_finished() -> bool:
            running = {p for p, cmd in children(proc.pid).items() if "reisom_nodes.player" in cmd}
            seen.update(running)
            return proc.poll() is not None or (bool(seen) and not running)

        wait_for(player_finished, 60, "the launched player to play the bag and exit")
        assert proc.poll() is None
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C
        output, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 0, output[-2000:]
    with BagReader(out) as reader:
        assert reader.topics["/camera/color/camera_info"].count == 20
        assert reader.topics["/reisom/object/pose"].count == 20
        assert reader.start_ns == 1_000_000_000


def _alive(pid: int) -> bool:
    try:
        stat = open(f"/proc/{pid}/stat").read()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_signal_to_launch_leaves_no_process_behind(tmp_path, ros_domain_id, sig):
    """SIGTERM (what systemd, docker, supervisors send) stops every node with a message; even SIGKILL of the
    launcher takes its nodes with it (PR_SET_PDEATHSIG), and the live optimizer's run worker with its node."""
    graph = tmp_path / "graph.yaml"
    graph.write_text(f"""mode: processes
domain_id: {ros_domain_id}
nodes:
  - kind: recorder
    parameters: {{output: "{tmp_path / 'rec.mcap'}", topics: ["/camera/color/camera_info"]}}
  - kind: optimizer
""")
    proc = subprocess.Popen([sys.executable, "-m", "reisom_nodes.cli.main", "launch", str(graph)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, stdin=subprocess.DEVNULL,
                            start_new_session=True)
    nodes: dict[int, str] = {}
    try:
        def both_running() -> bool:
            nodes.update(children(proc.pid))
            for pid in list(nodes):  # the live optimizer's run worker (a process of its own session)
                nodes.update(children(pid))
            return (len([c for c in nodes.values() if "reisom_nodes." in c]) >= 2 and
                    any("reisom_core.live.run_worker" in c for c in nodes.values())) or proc.poll() is not None

        wait_for(both_running, 60, "the two launched nodes and the optimizer's run worker")
        time.sleep(1.0)  # let them get past start-up
        assert proc.poll() is None
        t0 = time.monotonic()
        os.kill(proc.pid, sig)  # the launcher only, as a supervisor does: not its process group
        output, _ = proc.communicate(timeout=30)
        wait_for(lambda: not any(_alive(p) for p in nodes), 30, f"the nodes to end after {sig.name}")
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        for pid in nodes:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    assert elapsed < 30.0  # a few seconds on an idle machine (SIGINT, 5 s grace, SIGKILL); generous under load
    if sig == signal.SIGTERM:
        assert proc.returncode == 0, output[-2000:]
        assert "terminated by SIGTERM: stopping 2 node(s)" in output and "every node stopped" in output, output
