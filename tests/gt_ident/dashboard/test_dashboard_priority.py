"""The dashboard's CPU priority: every thread of the process, and threads started later, are lowered.

Run in a child process each time: lowering a priority cannot be undone without privilege."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]

CHILD = r"""
import json, os, sys, threading, time
sys.path.insert(0, sys.argv[1])
from gt_ident.dashboard.priority import lower_priority
stop = threading.Event()
before = threading.Thread(target=stop.wait, daemon=True); before.start()
time.sleep(0.05)
n = lower_priority(sys.argv[2])
out = {}
def probe():
    tid = threading.get_native_id()
    out["later"] = [os.sched_getscheduler(tid), os.getpriority(os.PRIO_PROCESS, tid)]
later = threading.Thread(target=probe); later.start(); later.join()
out["all"] = []
for t in (int(x) for x in os.listdir("/proc/self/task")):
    try:      # a thread of the runtime may end between the listing and the query (seen in CI)
        out["all"].append([os.sched_getscheduler(t), os.getpriority(os.PRIO_PROCESS, t)])
    except ProcessLookupError:
        pass
out["changed"] = n
stop.set(); before.join()
print(json.dumps(out))
"""


def _child(level: str) -> dict:
    r = subprocess.run([sys.executable, "-c", CHILD, str(ROOT / "gt_ident"), level], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread priorities are Linux semantics")
def test_idle_applies_to_existing_and_later_threads():
    out = _child("idle")
    assert out["changed"] >= 2                        # the main thread and the one started before
    import os
    assert all(policy == os.SCHED_IDLE for policy, _ in out["all"])
    assert out["later"][0] == os.SCHED_IDLE           # inherited by a thread created afterwards


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread priorities are Linux semantics")
def test_low_is_nice_10_everywhere():
    out = _child("low")
    assert all(nice >= 10 for _, nice in out["all"]) and out["later"][1] >= 10


def test_normal_changes_nothing_and_unknown_level_is_refused():
    assert _child("normal")["changed"] == 0
    r = subprocess.run([sys.executable, "-c", CHILD, str(ROOT / "gt_ident"), "realtime"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode != 0 and "cpu_priority must be one of normal, low, idle" in r.stderr
