"""ament_python package gt_sim (built with colcon; executables land in lib/gt_sim/).

Everything about the package is declared in setup.cfg (metadata, modules, data files, executables).
"""
from setuptools import setup

setup()
