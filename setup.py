"""ament_python package: works with `colcon build` and with `pip install .`."""

from glob import glob

from setuptools import Extension, find_packages, setup

package_name = "constrained_smc_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=[package_name, package_name + ".*", "sim_node", "sim_node.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.urdf")
                                              + glob("config/*.json")),
        ("share/" + package_name + "/launch", glob("launch/*.sh")),
    ],
    # Algorithm 1's hot loop in C (constrained_smc_ros/core/compiled.py): optional, the package falls
    # back to its Python reference without a compiler.  No contraction: bit for bit that reference.
    ext_modules=[Extension(package_name + ".core._algorithm1", [package_name + "/core/_algorithm1.c"],
                           extra_compile_args=["-O2", "-ffp-contract=off", "-fno-fast-math"], optional=True)],
    install_requires=["setuptools", "numpy", "matplotlib", "rosbags", "PyYAML"],
    zip_safe=False,
    maintainer="constrained_smc_ros maintainers",
    maintainer_email="maintainers@constrained-smc-ros.invalid",
    description="Robust sliding-mode joint control with time-varying velocity constraints for ROS 2",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "controller_node = constrained_smc_ros.ros.controller_node:main",
            "sim_node = sim_node.ros.two_link_sim_node:main",
            "mujoco_sim = sim_node.ros.mujoco_sim_node:main",
            "manager_node = constrained_smc_ros.ros.manager_node:main",
            "recorder_node = constrained_smc_ros.ros.recorder_node:main",
            "description_publisher = constrained_smc_ros.ros.description_publisher:main",
            "live_view = constrained_smc_ros.ros.live_view:main",
            "separation_monitor = constrained_smc_ros.ros.separation_monitor:main",
            "plot_run = constrained_smc_ros.analysis.plot_run:main",
            "offline_scenario = sim_node.loops.paper:main",
            "offline_arm = sim_node.loops.arm:main",
        ],
    },
)
