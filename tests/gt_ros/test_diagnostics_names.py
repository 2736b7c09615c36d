"""Whose /diagnostics status is whose when units share a domain (gt_ros.diagnostics)."""
from __future__ import annotations

import pytest

from gt_ros.diagnostics import in_namespace, status_name


@pytest.mark.parametrize("name, ns, mine", [
    ("/plant1/ident: valve health", "/plant1", True),
    ("/plant1/ident: valve health", "/plant1/", True),
    ("/site/plant1/sim: simulator", "/site", True),           # a node below the namespace
    ("/plant10/ident: valve health", "/plant1", False),       # a longer name is another unit
    ("/plant2/ident: valve health", "/plant1", False),
    ("ident: valve health", "/plant1", False),                # a status without a node namespace
    ("ident: valve health", "/", True),                       # the root namespace holds everything
    ("/plant2/ident: valve health", "/", True),
])
def test_a_status_belongs_to_the_namespace_of_its_node(name, ns, mine):
    assert in_namespace(name, ns) is mine


def test_status_name_is_the_fully_qualified_node_and_the_task():
    assert status_name("/plant2/ident", "valve health") == "/plant2/ident: valve health"
    assert in_namespace(status_name("/plant2/ident", "valve health"), "/plant2")
