"""``gt-dashboard``: the dashboard page on a recorded bag or a gt-fleet result folder (no ROS graph needed).

    gt-dashboard --bag BAG [--port 5006] [--address 127.0.0.1] [--max-samples N]
    gt-dashboard --fleet RESULT_DIR [--port 5006]

It serves until Ctrl-C / SIGTERM (exit 0); bad input (a bag that cannot be read, a folder without a fleet
table) prints the reason and exits 2. The live page is the ROS node: ``ros2 run gt_ident dashboard``.
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import Sequence

from gt_ident.bag import BagError
from gt_ident.dashboard.state import DashboardState


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gt-dashboard", description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--bag", type=Path, help="a rosbag2 MCAP bag folder (or one .mcap file)")
    src.add_argument("--fleet", type=Path, help="a gt-fleet valve-health result folder")
    ap.add_argument("--port", type=int, default=5006, help="TCP port (0: any free port); default 5006")
    ap.add_argument("--address", default="127.0.0.1", help="address to serve on; default 127.0.0.1")
    ap.add_argument("--max-samples", type=int, default=20000, help="rows shown per stream (thinned evenly)")
    ap.add_argument("--window-s", type=float, default=1e9, help="strip-chart width [s]; default: everything")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from gt_ident.dashboard.server import DashboardServerError, serve

    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        if args.bag is not None:
            from gt_ident.dashboard.offline import load_bag

            state = DashboardState(max_samples=max(args.max_samples, 10), max_events=max(args.max_samples, 10))
            view = load_bag(args.bag, state)
            print(f"gt-dashboard: {view.bag}: " + ", ".join(f"{k} {v} rows" + (f" ({view.thinned[k]} thinned)"
                                                              if view.thinned.get(k) else "")
                                                              for k, v in view.rows.items()))
            server = serve(state, port=args.port, address=args.address, source=f"bag {args.bag}",
                           window_s=args.window_s, max_rows=max(args.max_samples, 10))
        else:
            from gt_ident.dashboard.fleet_page import FleetError, serve_fleet

            try:
                server = serve_fleet(args.fleet, port=args.port, address=args.address)
            except FleetError as exc:
                print(f"gt-dashboard: {exc}", file=sys.stderr)
                return 2
    except (BagError, OSError) as exc:
        print(f"gt-dashboard: {exc}", file=sys.stderr)
        return 2
    except DashboardServerError as exc:
        print(f"gt-dashboard: {exc}", file=sys.stderr)
        return 2
    print(f"gt-dashboard: serving {server.url} (Ctrl-C to stop)", flush=True)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
