from setuptools import find_packages, setup

package_name = "q2p_runtime"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    package_data={package_name: ["*.xml"]},  # fastdds_profile.xml: every q2p process's Fast DDS settings (ros_env)
    include_package_data=True,
    zip_safe=False,
    maintainer="q2p developers",
    maintainer_email="dev@q2p.invalid",
    description=open("package.xml").read().split("<description>")[1].split("</description>")[0],
    license="BSD-3-Clause",
)
