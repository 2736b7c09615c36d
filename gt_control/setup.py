"""ament_python package gt_control (built with colcon; executables land in lib/gt_control/)."""
from glob import glob

from setuptools import find_packages, setup

package_name = "gt_control"
setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", sorted(glob("launch/*.launch.py"))),
        ("share/" + package_name + "/config", sorted(glob("config/*.yaml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="gt maintainers",
    maintainer_email="gt-maintainers@example.com",
    description="Scaled discrete-time H2 outer loop for the gas turbine.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "control_node = gt_control.entry:control_node",
        ],
    },
)
