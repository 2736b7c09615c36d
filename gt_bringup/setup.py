"""ament_python package gt_bringup: the whole gt graph (launch/gt.launch.py, launch/gt.graph.yaml).

Why a package of its own: the whole-graph launch starts nodes of gt_sim, gt_ident and gt_control, so it
depends on all three; in any one of them it would make that package depend on its peers (gt_sim would
need gt_ident and gt_control installed to be launched). Each node package keeps its own config/ and a
launch file for its own node(s).
"""
from glob import glob

from setuptools import find_packages, setup

package_name = "gt_bringup"
setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", sorted(glob("launch/*.launch.py")) + sorted(glob("launch/*.graph.yaml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="gt maintainers",
    maintainer_email="gt-maintainers@example.com",
    description="The whole gt graph: simulator, online identification, outer loop, optional recorder.",
    license="Apache-2.0",
)
