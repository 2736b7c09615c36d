"""The operator's dashboard: a Bokeh page of the live unit, a recorded bag or a gt-fleet result folder.

``state`` (bounded rolling store), ``page`` (the Bokeh document), ``server`` (Bokeh server in a thread),
``offline`` (a bag / fleet folder into a state), ``access`` (loopback open, elsewhere TLS and a login),
``users`` (the PBKDF2 users file), ``auth`` (the login pages and Bokeh's auth hooks) and ``cli``
(``gt-dashboard``) need no ROS; ``node`` is the live ROS node (``ros2 run gt_ident dashboard``) and is not
imported here.
"""
from gt_ident.dashboard.state import Curve, DashboardState, Plant, Update

__all__ = ["Curve", "DashboardState", "Plant", "Update"]
