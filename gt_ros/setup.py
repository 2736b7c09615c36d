"""ament_python package gt_ros: the ROS shell shared by the nodes of gt_sim, gt_ident and gt_control.

Why a package of its own: gt_sim does not depend on gt_ident or gt_control (nor they on it), so the code
every node's shell repeats -- parameter descriptors, SIGINT/SIGTERM handling, the spin-and-shut-down main
loop, the console entry point that exits quietly during slow imports -- lives below all three.
No algorithm here; no executables.
"""
from setuptools import find_packages, setup

package_name = "gt_ros"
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
    description="The ROS shell every gt node shares (descriptors, signals, main loop, entry point).",
    license="Apache-2.0",
)
