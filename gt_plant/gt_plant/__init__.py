"""gt_plant: a real unit's control system over OPC UA (see docs/guides/real_unit.md)."""
