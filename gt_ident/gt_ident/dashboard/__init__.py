"""The operator's dashboard: a Bokeh page of the live unit, a recorded bag or a gt-fleet result folder.

``state`` (bounded rolling store), ``page`` (the Bokeh document), ``server`` (Bokeh server in a thread),
``offline`` (a bag / fleet folder into a state) and ``cli`` (``gt-dashboard``) need no ROS; ``node`` is the
live ROS node (``ros2 run gt_ident dashboard``) and is not imported here.
"""
from gt_ident.dashboard.state import Curve, DashboardState, Plant, Update

__all__ = ["Curve", "DashboardState", "Plant", "Update"]
