"""Whose entry a /diagnostics status is, when several units share one ROS domain (no ROS imports).

``/diagnostics`` is one global topic: every node of every unit on the domain publishes its
``DiagnosticArray`` there. A gt node names each status ``<fully qualified node name>: <task>``
(``/plant2/ident: valve health``), so any viewer (the dashboard, rqt's monitors, a bag) can tell two units'
``ident`` apart, and a per-unit consumer keeps its own unit's entries by the namespace prefix of the name.
"""
from __future__ import annotations

__all__ = ["in_namespace", "status_name"]


def status_name(node_fqn: str, task: str) -> str:
    """The name of one status of a node: ``/plant1/sim: simulator``."""
    return f"{node_fqn}: {task}"


def in_namespace(name: str, namespace: str) -> bool:
    """True when the status ``name`` is one of a node in ``namespace`` or below it (the root namespace ``/``
    holds every node; ``/plant1`` does not hold ``/plant10``). A name without a namespace prefix (a node
    that does not follow the naming above) belongs only to the root namespace."""
    ns = namespace.rstrip("/")
    return not ns or name.startswith(ns + "/")
