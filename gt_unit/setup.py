"""ament_python package gt_unit: what gt knows of one unit, shared by gt_ident and gt_control.

Why a package of its own: the outer loop (gt_control) needs the unit's profile and how a live node reads
its signals, not the identification stack (Dask, Bokeh, pyarrow) nor the simulator. gt_unit holds the unit
profile (`gt_unit.profile`), the signal units (`gt_unit.units`) and the live graph's topics and field
readers (`gt_unit.topics`). No ROS, no algorithm, no executables.

Everything about the package is declared in setup.cfg (metadata, modules, data files, executables).
"""
from setuptools import setup

setup()
