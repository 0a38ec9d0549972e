import os
from glob import glob

from setuptools import find_packages, setup

package_name = "q2p_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        # The profiles and scenarios live in the workspace's top-level config/; installed here so
        # an installed launcher finds them without the source tree.
        ("share/" + package_name + "/config", glob("../../config/*.yaml")),
        ("share/" + package_name + "/config/scenarios", glob("../../config/scenarios/*.yaml")),
        ("share/" + package_name + "/config/vehicles", glob("../../config/vehicles/*.yaml")),
        # The flight logs the scenarios name as ${data_dir} (data/README.md), one entry per folder.
        ("share/" + package_name + "/data", glob("../../data/*.md")),
        *[
            ("share/" + package_name + "/data/" + os.path.basename(d), sorted(glob(d + "/*")))
            for d in sorted(glob("../../data/*")) if os.path.isdir(d)
        ],
    ],
    include_package_data=True,
    zip_safe=False,
    maintainer="q2p developers",
    maintainer_email="dev@q2p.invalid",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "q2p-launch = q2p_bringup.launch:cli",
            "q2p-envelope = q2p_bringup.envelope:main",
            "q2p-flightlog = q2p_bringup.flightlog:main",
        ],
    },
)
