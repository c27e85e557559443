"""Test-wide setup: every rclpy process the tests start stays on loopback, and each ROS test gets its own
``rclpy.Context`` and ROS domain so tests running side by side never see each other's topics."""

from __future__ import annotations

import itertools
import os

# Before anything imports rclpy (DDS discovery range is read when a participant is created).
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import signal  # noqa: E402

import pytest  # noqa: E402

# A shell starts background jobs with SIGINT ignored, and children inherit an ignored signal (Python then installs
# no KeyboardInterrupt handler): the tests that stop a child with SIGINT would test nothing. A handler of this process
# is reset to the default in every child it starts.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

_domains = itertools.count((os.getpid() * 7) % 60)


def next_domain_id() -> int:
    """A ROS domain (120..179) distinct for each call in this pytest process."""
    return 120 + next(_domains) % 60


@pytest.fixture
def ros_domain_id(monkeypatch: pytest.MonkeyPatch) -> int:
    """A fresh ROS domain, exported as ROS_DOMAIN_ID for the processes the test starts."""
    domain = next_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    return domain


@pytest.fixture
def rclpy_context(ros_domain_id: int):
    """An initialized ``rclpy.Context`` on the test's own domain, shut down after the test."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        yield context
    finally:
        context.try_shutdown()
