"""The generated Python class of a ROS type name as a bag records it (``pkg/msg/Type``), for the recorder's
raw subscriptions and the player's publishers (no rclpy: the message package is imported by name)."""
from __future__ import annotations

import importlib

__all__ = ["message_class"]


def message_class(type_name: str) -> type:
    """``pkg/msg/Type`` -> the generated Python class (the ROS 2 type support must be installed);
    ImportError, AttributeError or ValueError when it is not."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
