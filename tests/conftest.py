"""Shared pytest setup: core packages importable from the source tree."""
from __future__ import annotations

import os
import signal
import sys
import zlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("gt_ros", "gt_unit", "gt_sim", "gt_ident", "gt_control", "gt_plant", "gt_bringup"):
    p = str(ROOT / pkg)
    if p not in sys.path:
        sys.path.insert(0, p)

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _xdist_worker() -> int | None:
    """The number of this pytest-xdist worker (gw0 -> 0, gw1 -> 1, ...), None when not under xdist."""
    w = os.environ.get("PYTEST_XDIST_WORKER", "")
    return int(w[2:]) if w.startswith("gw") and w[2:].isdigit() else None


def _test_domain_id() -> int:
    """Every test run gets its own DDS domain: a serial run 10..54 by pid, or GT_TEST_DOMAIN_ID when given.

    Under pytest-xdist every worker is a run of its own, in 55..99: worker N of one run takes the run's
    domain plus N (by the run's shared id, so two workers of one run never meet), and a given
    GT_TEST_DOMAIN_ID d becomes d + 50 + 100*N for worker N, which is written back to GT_TEST_DOMAIN_ID so
    fixtures that prefer it (integration's own_domain, gt_ros' domain) stay on this worker's domain.
    The two ranges keep `make test`'s tiers apart: its serial integration tier runs beside the xdist unit tier.
    """
    given = os.environ.get("GT_TEST_DOMAIN_ID")
    worker = _xdist_worker()
    if worker is None:
        return int(given) if given else 10 + os.getpid() % 45
    if given:
        domain = (int(given) + 50 + 100 * worker) % 233     # 0..232: the DDS domain ids ROS 2 accepts
        os.environ["GT_TEST_DOMAIN_ID"] = str(domain)
        return domain
    run = zlib.crc32(os.environ.get("PYTEST_XDIST_TESTRUNUID", str(os.getppid())).encode())
    return 55 + (run + worker) % 45


# Every test run (every xdist worker) gets its own DDS domain and stays on this host, so concurrent
# runs never see each other's nodes. Set before anything initialises rclpy; child processes inherit it.
os.environ["ROS_DOMAIN_ID"] = str(_test_domain_id())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
sys.path.insert(0, str(ROOT / "ros2_ws" / "tools"))
sys.path.insert(0, str(ROOT / "tests"))
# shared fixtures of the chapter tests (ssi_fixtures, bridge_cases, bag_craft, ...; synthetic_plants, ...)
for helpers in ("gt_ident", "gt_control"):
    if str(ROOT / "tests" / helpers) not in sys.path:
        sys.path.insert(0, str(ROOT / "tests" / helpers))
os.environ.setdefault("MPLBACKEND", "Agg")


def _sigterm_to_keyboard_interrupt(signum, frame):  # noqa: ARG001
    """A test run stopped with SIGTERM (e.g. by `timeout`) still runs its teardowns, so every
    process a test started is stopped by pid."""
    raise KeyboardInterrupt("SIGTERM")


signal.signal(signal.SIGTERM, _sigterm_to_keyboard_interrupt)


# -- markers (registered in pytest.ini) -------------------------------------------------------------
INTEGRATION = ROOT / "tests" / "integration"
# Integration tests that take more than a minute on the 2-core machine (pytest --durations): `-m "not slow"`
# leaves them out of a quick run; `make test` runs them.
SLOW = frozenset({
    "tests/integration/test_soak.py::test_soak_with_kills_and_fault",
    "tests/integration/test_two_units.py::test_two_units_on_one_domain_record_judge_and_show_only_their_own",
    "tests/integration/test_dashboard_live.py::test_dashboard_page_follows_the_live_graph_and_shows_the_fault",
})


@pytest.hookimpl(tryfirst=True)          # before -m deselects by marker
def pytest_collection_modifyitems(config, items):  # noqa: ARG001
    """Every test under tests/integration is `integration` (ROS graphs, run serially); the long ones `slow`."""
    for item in items:
        if INTEGRATION in Path(str(item.fspath)).resolve().parents:
            item.add_marker(pytest.mark.integration)
        if item.nodeid.split("[", 1)[0] in SLOW:
            item.add_marker(pytest.mark.slow)
