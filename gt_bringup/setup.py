"""ament_python package gt_bringup: the whole gt graph (launch/gt.launch.py, launch/gt.graph.yaml).

Why a package of its own: the whole-graph launch starts nodes of gt_sim, gt_ident and gt_control, so it
depends on all three; in any one of them it would make that package depend on its peers (gt_sim would
need gt_ident and gt_control installed to be launched). Each node package keeps its own config/ and a
launch file for its own node(s).

Everything about the package is declared in setup.cfg (metadata, modules, data files, executables).
"""
from setuptools import setup

setup()
