from setuptools import find_packages, setup

package_name = "q2p_target_model"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    # The JSBSim aircraft files ship inside the package and load through importlib.resources.
    package_data={package_name: ["jsbsim_root/aircraft/x8/*.xml", "jsbsim_root/engine/.keep", "jsbsim_root/systems/.keep", "csrc/*.c"]},
    include_package_data=True,
    zip_safe=False,
    maintainer="q2p developers",
    maintainer_email="dev@q2p.invalid",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "target_model_node = q2p_target_model.node:main",
            "scenario_player = q2p_target_model.scenario_node:main",
        ],
    },
)
