"""ament_python package gt_ros: the ROS shell shared by the nodes of gt_sim, gt_ident and gt_control.

Why a package of its own: gt_sim does not depend on gt_ident or gt_control (nor they on it), so the code
every node's shell repeats -- parameter descriptors, SIGINT/SIGTERM handling, the spin-and-shut-down main
loop, the console entry point that exits quietly during slow imports -- lives below all three.
No algorithm here; no executables.

Everything about the package is declared in setup.cfg (metadata, modules, data files, executables).
"""
from setuptools import setup

setup()
