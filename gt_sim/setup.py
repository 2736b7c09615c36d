"""ament_python package gt_sim (built with colcon; executables land in lib/gt_sim/)."""
from glob import glob

from setuptools import find_packages, setup

package_name = "gt_sim"


def files(pattern: str) -> list[str]:
    """Package-relative files (this package's own launch/ and config/)."""
    return sorted(glob(pattern))


setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", files("launch/*.launch.py")),
        ("share/" + package_name + "/config", files("config/*.yaml")),
        ("share/" + package_name + "/profiles", files("profiles/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="gt maintainers",
    maintainer_email="gt-maintainers@example.com",
    description="Nonlinear single-shaft gas turbine simulator with fuel valve, VIGV, existing controllers, faults and identification experiments.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim_node = gt_sim.entry:sim_node",
        ],
    },
)
