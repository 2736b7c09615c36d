"""docs/reference/ is what ros2_ws/tools/gen_reference.py makes of the code (parameters, topics, CLIs)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_reference_is_generated_from_the_code():
    r = subprocess.run([sys.executable, str(ROOT / "ros2_ws/tools/gen_reference.py"), "--check"],
                       capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
