"""``gt-fleet``: fleet analytics on Dask (valve-health trends, archival SSI).

    gt-fleet valve-health FLEET.yaml --out DIR [--scheduler tcp://HOST:PORT] [--window N --hop N]
                          [--level L --horizon-days D]
    gt-fleet ssi FLEET.yaml --out DIR [--scheduler tcp://HOST:PORT] [--pooled] [--order N --rows N]
                 [--rtol X --min-length N --max-segments N --minimal]

Without ``--scheduler`` an embedded LocalCluster sized to the machine runs the job (loopback only).
``valve-health`` also gives each unit's valve-health trend and when it crosses τ, as ``gt-valve-health``
(``--level`` of the interval, default 0.9; a warning when it starts within ``--horizon-days``, default 14,
of the unit's last judged window): ``DIR/prognosis-<unit>.json`` / ``.png`` and the units ranked by that
crossing in ``DIR/summary.md``.
The last line printed is one JSON object of figures. Exit codes: 0 done (also when some files failed:
they are rows with their reason; also on SIGINT/SIGTERM, after saying so), 2 unusable fleet file or
arguments, 3 the cluster cannot be reached.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
from functools import partial
from pathlib import Path
from typing import Sequence

from gt_ident.fleet.engine import EngineError, open_client, run, run_serial
from gt_ident.fleet.spec import FleetSpecError, load_fleet
from gt_ident.fleet.valve import WindowConfig
from gt_ident.online import add_prognosis_options, prognosis_config


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("fleet", help="fleet file (YAML: units with profile, baseline, archive)")
    p.add_argument("--out", required=True, help="output folder (results per task are kept here for reruns)")
    p.add_argument("--scheduler", default=None, help="tcp://HOST:PORT of an existing Dask scheduler")
    p.add_argument("--workers", type=int, default=None, help="embedded cluster size (default: the cores)")
    p.add_argument("--serial", action="store_true", help="no Dask: a plain loop in this process")
    p.add_argument("--no-progress", action="store_true")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gt-fleet", description="Fleet analytics on Dask distributed.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    vh = sub.add_parser("valve-health", help="every window of every archive file against the unit's baseline")
    _common(vh)
    vh.add_argument("--window", type=int, default=None,
                    help="window length [samples] (default: each profile's identification.window)")
    vh.add_argument("--hop", type=int, default=None, help="window hop [samples] (default: identification.hop)")
    vh.add_argument("--validate-fraction", type=float, default=None,
                    help="share of each window kept for validation (default: identification.validate_fraction)")
    add_prognosis_options(vh)
    ss = sub.add_parser("ssi", help="chapter-4 segmented SSI: map per file on the workers, reduce here")
    _common(ss)
    ss.add_argument("--order", type=int, default=3, help="model order n (the segment search tests for it)")
    ss.add_argument("--rows", type=int, default=4, help="block rows of the Hankel matrices")
    ss.add_argument("--rtol", type=float, default=1e-3, help="rank tolerance of the search and the tests (as gt-ssi)")
    ss.add_argument("--min-length", type=int, default=None, help="shortest usable piece [samples] (Sontag's bound)")
    ss.add_argument("--max-segments", type=int, default=None, help="at most this many pieces")
    ss.add_argument("--minimal", action="store_true",
                    help="stop adding pieces once the rank tests pass (as gt-ssi); default: also keep every piece "
                         "that satisfies (4.41) on its own")
    ss.add_argument("--pooled", action="store_true", help="one model over all units (they share a model)")
    ss.add_argument("--inputs", default="n_gp,vigv_cmd,lube_oil_pressure", help="input columns")
    ss.add_argument("--outputs", default="t_brg23,t_gpthrust", help="output columns")
    ss.add_argument("--index", default="k", help="sample index column (a jump is a gap)")
    ss.add_argument("--period", type=float, default=3600.0, help="sample period [s]")
    return ap


def _ssi(a: argparse.Namespace, execute) -> dict:
    from gt_ident.fleet.ssi import SsiColumns, SsiSettings, ssi_job

    cols = SsiColumns(tuple(a.inputs.split(",")), tuple(a.outputs.split(",")), a.index, a.period)
    st = SsiSettings(a.order, a.rows, rtol=a.rtol, min_length=a.min_length, max_segments=a.max_segments,
                     keep_exciting=not a.minimal)
    return ssi_job(load_fleet(a.fleet), a.out, execute, cols, st, pooled=a.pooled)


def _valve_health(a: argparse.Namespace, execute) -> dict:
    from gt_ident.fleet.jobs import valve_health
    from gt_ident.fleet.report import summary, write_outputs

    spec = load_fleet(a.fleet)
    res = valve_health(spec, WindowConfig(a.window, a.hop, a.validate_fraction), a.out, execute,
                       prognosis_config(a))
    made = write_outputs(res, a.out)
    return {**summary(res), "table": str(made["table"])}


def _stop(signum, frame):
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    signal.signal(signal.SIGTERM, _stop)
    a = parser().parse_args(argv)
    job = _valve_health if a.cmd == "valve-health" else _ssi
    try:
        if a.cmd == "valve-health":
            WindowConfig(a.window, a.hop, a.validate_fraction)
            prognosis_config(a)
        else:
            from gt_ident.fleet.ssi import SsiSettings

            SsiSettings(a.order, a.rows, rtol=a.rtol, min_length=a.min_length, max_segments=a.max_segments)
        Path(a.out).mkdir(parents=True, exist_ok=True)
        if a.serial:
            figures = job(a, run_serial)
        else:
            with open_client(a.scheduler, a.workers) as client:
                figures = job(a, partial(run, client, progress=not a.no_progress))
    except (FleetSpecError, ValueError, OSError) as exc:
        print(f"gt-fleet: {exc}", file=sys.stderr)
        print(json.dumps({"error": str(exc)}))
        return 2
    except EngineError as exc:
        print(f"gt-fleet: {exc}", file=sys.stderr)
        print(json.dumps({"error": str(exc)}))
        return 3
    except KeyboardInterrupt:
        print("gt-fleet: interrupted; finished tasks are kept in --out, a rerun continues", file=sys.stderr)
        print(json.dumps({"interrupted": True}))
        return 0
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
