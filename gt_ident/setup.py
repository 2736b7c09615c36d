"""ament_python package gt_ident (built with colcon; executables land in lib/gt_ident/)."""
from glob import glob

from setuptools import find_packages, setup

package_name = "gt_ident"
setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", sorted(glob("launch/*.launch.py"))),
        ("share/" + package_name + "/config", sorted(glob("config/*.yaml"))),
        ("share/" + package_name + "/foxglove", ["foxglove/gt_layout.json"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="gt maintainers",
    maintainer_email="gt-maintainers@example.com",
    description="Online closed-loop Hammerstein and COBRA identification, valve health, recording, replay and segmented subspace identification.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ident_node = gt_ident.entry:ident_node",
            "recorder = gt_ident.entry:recorder",
            "player = gt_ident.entry:player",
            "gt-ssi = gt_ident.subspace.cli:main",
            "gt-fleet = gt_ident.fleet.cli:main",
            "gt-valve-health = gt_ident.hammerstein.cli:main",
            "gt-import = gt_ident.bag.import_tool:main",
            "gt-bag = gt_ident.bag.cli:main",
            "dashboard = gt_ident.entry:dashboard",
            "gt-dashboard = gt_ident.dashboard.cli:main",
        ],
    },
)
