"""Fixtures of the headless integration tests."""
from __future__ import annotations

import os
import time

import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node


def _own_domain_id() -> str:
    given = os.environ.get("GT_TEST_DOMAIN_ID")
    return given or str(100 + (os.getpid() * 7 + int(time.time() * 1000)) % 100)


@pytest.fixture
def own_domain(monkeypatch):
    """A DDS domain of this test alone (100..199: outside the 10..99 of conftest's per-run domains), so graphs that other
    test runs on this machine start can never feed this test's nodes. Request it before `probe`.
    ``GT_TEST_DOMAIN_ID`` (one per concurrent test run, e.g. per engineer) wins: a random domain of two
    runs may meet, two given ones never do."""
    monkeypatch.setenv("ROS_DOMAIN_ID", _own_domain_id())


@pytest.fixture(scope="module")
def own_module_domain():
    """As ``own_domain``, for a module-scoped graph shared by the tests of one module."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ROS_DOMAIN_ID", _own_domain_id())
        yield


@pytest.fixture
def probe():
    """A probe node in its own rclpy context with an executor to spin (node, executor)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = Node("probe", context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    yield node, ex
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)
