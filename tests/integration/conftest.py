"""Fixtures of the headless integration tests."""
from __future__ import annotations

import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node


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
