"""ament_python package gt_unit: what gt knows of one unit, shared by gt_ident and gt_control.

Why a package of its own: the outer loop (gt_control) needs the unit's profile and how a live node reads
its signals, not the identification stack (Dask, Bokeh, pyarrow) nor the simulator. gt_unit holds the unit
profile (`gt_unit.profile`), the signal units (`gt_unit.units`) and the live graph's topics and field
readers (`gt_unit.topics`). No ROS, no algorithm, no executables.
"""
from setuptools import find_packages, setup

package_name = "gt_unit"
setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="gt maintainers",
    maintainer_email="gt-maintainers@example.com",
    description="One unit as gt knows it: profile, signal units, live topics (no ROS).",
    license="Apache-2.0",
)
