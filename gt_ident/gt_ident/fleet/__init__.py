"""Fleet analytics on Dask distributed: valve-health trends (chapter 3) and archival SSI (chapter 4).

The public API; modules: ``spec`` (the fleet file), ``unit`` (a unit profile as a task argument),
``store`` (keyed atomic task results), ``valve`` (the valve-health tasks), ``jobs`` (task lists),
``engine`` (Dask client: embedded or a cluster), ``report`` (table, trend plots, prognosis per unit ranked by
its tau crossing, summary; matplotlib),
``ssi`` (map/reduce SSI with the segment search), ``ssi_report`` (its figure), ``cli`` (gt-fleet) and
``synthetic`` (test/bench fleet; imports gt_sim, not imported here).
"""
from gt_ident.fleet.engine import Call, EngineError, Ref, open_client, run, run_serial
from gt_ident.fleet.jobs import ValveHealthRun, valve_health
from gt_ident.fleet.spec import FleetSpec, FleetSpecError, UnitEntry, load_fleet
from gt_ident.fleet.unit import FleetUnit, ProfileError, load_unit
from gt_ident.fleet.valve import WindowConfig, archive_task, baseline_task, file_rows, iter_windows, unit_task

__all__ = ["Call", "EngineError", "FleetSpec", "FleetSpecError", "FleetUnit", "ProfileError", "Ref",
           "UnitEntry", "ValveHealthRun", "WindowConfig", "archive_task", "baseline_task", "file_rows", "unit_task",
           "iter_windows", "load_fleet", "load_unit", "open_client", "run", "run_serial", "valve_health"]
