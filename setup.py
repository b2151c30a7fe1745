"""ament_python package topo_spn (also pip-installable: ``pip install -e .``)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "topo_spn"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.rviz")),
        (f"share/{PACKAGE}/config/categories", glob("config/categories/*.yaml")),
        (f"share/{PACKAGE}/config/training", glob("config/training/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    package_data={PACKAGE: ["py.typed", "ros/fastdds_discovery.xml", "ros/fastdds_localhost_udp.xml", "ros/fastdds_udp.xml"]},
    python_requires=">=3.11",
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="topo_spn maintainers",
    maintainer_email="maintainers@topo-spn.dev",
    description="Topological maps of buildings with sum-product networks (ROS 2 Jazzy).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "topo-spn = topo_spn.cli:main",
            "topo_mapper = topo_spn.ros.mapper_node:main",
            "spn_inference = topo_spn.ros.inference_node:main",
        ],
    },
)
