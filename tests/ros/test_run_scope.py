"""Offline runs get a ROS domain no other run holds (a flocked lock file that every process of the run keeps
open) and a DDS partition token of their own, so concurrent or stale runs cannot exchange a message."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import pytest

pytestmark = pytest.mark.ros


def test_domains_are_exclusive_and_named_when_taken():
    from reisom_core.errors import InputError
    from reisom_nodes.run_scope import RunScope, domain_is_held

    a = RunScope.acquire()
    b = RunScope.acquire()
    try:
        assert a.domain_id != b.domain_id
        assert domain_is_held(a.domain_id) and domain_is_held(b.domain_id)
        with pytest.raises(InputError, match=f"ROS domain {a.domain_id} is in use by another reisom run"):
            RunScope.acquire(a.domain_id)
        assert b.env()["ROS_DOMAIN_ID"] == str(b.domain_id)
    finally:
        a.release()
        b.release()
    assert not domain_is_held(a.domain_id)
    with RunScope.acquire(a.domain_id) as again:  # free once released
        assert again.domain_id == a.domain_id
    with pytest.raises(InputError, match="0..232"):
        RunScope.acquire(400)


def test_a_domain_stays_held_while_any_process_of_the_run_lives():
    from reisom_nodes.run_scope import RunScope, domain_is_held

    scope = RunScope.acquire()
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"], pass_fds=scope.pass_fds)
    try:
        scope.release()  # the parent is done, a (stale) node of its run is not
        assert domain_is_held(scope.domain_id)
    finally:
        child.kill()
        child.wait()
    assert not domain_is_held(scope.domain_id)


_PUB = textwrap.dedent("""
    import sys, time, rclpy
    from rclpy.context import Context
    from std_msgs.msg import String
    import reisom_nodes.node_base
    c = Context(); rclpy.init(context=c)
    n = rclpy.create_node("pub_" + sys.argv[1], context=c)
    p = n.create_publisher(String, "/scope_test", 10)
    t0 = time.time()
    while time.time() - t0 < float(sys.argv[2]):
        p.publish(String(data=sys.argv[1])); time.sleep(0.05)
""")
_SUB = textwrap.dedent("""
    import sys, time, rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String
    import reisom_nodes.node_base
    c = Context(); rclpy.init(context=c)
    n = rclpy.create_node("sub", context=c)
    got = set()
    n.create_subscription(String, "/scope_test", lambda m: got.add(m.data), 10)
    e = SingleThreadedExecutor(context=c); e.add_node(n)
    t0, first = time.time(), None
    while time.time() - t0 < float(sys.argv[1]) and (first is None or time.time() - first < 3.0):
        e.spin_once(timeout_sec=0.05)
        if got and first is None:
            first = time.time()  # then 3 s more: a foreign publisher that could reach it would have by then
    print(",".join(sorted(got)))
""")


@pytest.mark.slow
def test_another_runs_partition_cannot_enter(tmp_path):
    from reisom_nodes import run_scope

    domain = 150 + os.getpid() % 40

    def env(token: str | None) -> dict[str, str]:
        e = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        e.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
        e.pop(run_scope.PROFILE_ENV, None)
        if token is not None:
            path = tmp_path / f"reisom-run-0-{token}.fastdds.xml"
            path.write_text(run_scope._profile_with_partition(token))
            e[run_scope.PROFILE_ENV] = str(path)
        return e

    pubs = [subprocess.Popen([sys.executable, "-c", _PUB, name, "300"], env=env(token), stdin=subprocess.DEVNULL)
            for name, token in (("mine", "aaaa"), ("other", "bbbb"), ("plain", None))]
    try:
        time.sleep(0.5)
        sub = subprocess.run([sys.executable, "-c", _SUB, "120"], env=env("aaaa"), capture_output=True, text=True,
                             timeout=240, stdin=subprocess.DEVNULL)
    finally:
        for p in pubs:
            p.kill()
            p.wait()
    assert sub.returncode == 0, sub.stderr[-2000:]
    assert sub.stdout.strip() == "mine"  # only the publisher with this run's token reached it


_PRIVATE_RUN = textwrap.dedent("""
    import sys, time, rclpy
    from rclpy.context import Context
    from std_msgs.msg import String
    from reisom_core.io.cdr import deserialize
    from reisom_nodes import run_scope
    from reisom_nodes.graph import Graph, NodeSpec
    pre = Context(); rclpy.init(context=pre)  # a participant exists before the run (as in pytest or a bench)
    pre_node = rclpy.create_node("already_here", context=pre)
    pre_pub = pre_node.create_publisher(String, "/scope_test", 10)  # a node of this process outside the run
    assert run_scope.process_token() is None  # no partition can be applied here any more
    everyone = {"mine", "foreign", "same process"}
    needed = 0.0  # how long the control took until every publisher reached it
    for private in (False, True):
        with run_scope.RunScope.acquire(int(sys.argv[1])) as scope:  # the foreign publisher's domain
            spec = NodeSpec("recorder", parameters={"offline": True, "output": "/dev/null", "stream": False,
                                                    "topics": ["/scope_test:std_msgs/msg/String"]})
            graph = Graph([spec], "in_process", scope=scope, private=private)
            graph.start()
            node = rclpy.create_node("mine", context=graph.context)
            pub = node.create_publisher(String, "/scope_test", 10)
            graph.executor.add_node(node)
            recorder = graph.nodes[spec.name]
            # the control (shared) listens until every publisher reached it (discovery across processes takes
            # its time on a busy machine); the private run then listens twice as long as the control needed, and
            # at least 3 s after its own first message: a publisher that could reach it would have by then
            t0, first = time.time(), None
            while time.time() - t0 < 120:
                pub.publish(String(data="mine")); pre_pub.publish(String(data="same process"))
                time.sleep(0.05)
                with recorder.recording.lock:
                    got = {deserialize(m[4], "std_msgs/msg/String").data for m in recorder.recording.messages}
                if first is None and got:
                    first = time.time()
                if not private and got >= everyone:
                    break
                if private and first is not None and time.time() - first >= max(3.0, 2 * needed):
                    break
            if not private:
                needed = time.time() - t0
            graph.executor.remove_node(node)
            node.destroy_node()
            graph.stop()
        print(("private" if private else "shared") + ":" + ",".join(sorted(got)), flush=True)
""")


@pytest.mark.slow
def test_an_in_process_run_is_private_per_run_even_after_a_participant_exists():
    """In a process whose DDS profile is already fixed (no partition token possible), an in-process run's
    Context does no discovery: a foreign publisher on the run's domain and another node of the same process
    cannot enter, while the run's own nodes talk. The same run without it (the control) does receive both, so
    the publishers could have reached it."""
    from reisom_nodes import run_scope

    domain = 150 + (os.getpid() + 7) % 40
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    for name in ("FASTDDS_DEFAULT_PROFILES_FILE", run_scope.PROFILE_ENV):  # no run profile inherited from this
        env.pop(name, None)  # process (an earlier test's scope): the worker must be a plain process
    foreign = subprocess.Popen([sys.executable, "-c", _PUB, "foreign", "300"], env=env, stdin=subprocess.DEVNULL)
    try:
        time.sleep(0.5)
        run = subprocess.run([sys.executable, "-c", _PRIVATE_RUN, str(domain)], env=env, capture_output=True,
                             text=True, timeout=420, stdin=subprocess.DEVNULL)
    finally:
        foreign.kill()
        foreign.wait()
    assert run.returncode == 0, run.stderr[-3000:]
    lines = dict(line.split(":", 1) for line in run.stdout.split() if ":" in line)
    assert set(lines["shared"].split(",")) >= {"mine", "foreign"}, lines  # the control: both could reach it
    assert lines["private"] == "mine", lines  # only the run's own node
