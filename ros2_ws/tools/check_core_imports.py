#!/usr/bin/env python3
"""Fail when a core module imports rclpy.

Functional core, thin shell: only node / recorder / player / launcher modules may use ROS; every
algorithm module must run from a notebook without it.
"""
from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SHELL = re.compile(r"(node|nodes|recorder|player|launch|launcher|_ros)[^/]*\.py$")


def imports_rclpy(path: Path) -> bool:
    tree = ast.parse(path.read_text(), filename=str(path))
    for n in ast.walk(tree):
        if isinstance(n, ast.Import) and any(a.name.split(".")[0] == "rclpy" for a in n.names):
            return True
        if isinstance(n, ast.ImportFrom) and (n.module or "").split(".")[0] == "rclpy":
            return True
    return False


def main() -> int:
    bad = [
        p.relative_to(ROOT)
        for pkg in ("gt_sim", "gt_ident", "gt_control", "gt_bringup")
        for p in sorted((ROOT / pkg / pkg).rglob("*.py"))
        if not SHELL.search(p.name) and imports_rclpy(p)
    ]
    for p in bad:
        print(f"{p}: core module imports rclpy (move the ROS part into a node module)")
    print(f"core-import check: {len(bad)} violation(s)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
