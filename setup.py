"""ament_python package: works with `colcon build` and with `pip install .`."""

from glob import glob

from setuptools import Extension, setup

package_name = "constrained_smc_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name, package_name + ".models", "sim_node"],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.urdf")),
        ("share/" + package_name + "/launch", glob("launch/*.sh")),
    ],
    # Algorithm 1's hot loop in C (constrained_smc_ros/compiled.py): optional, the package falls
    # back to its Python reference without a compiler.  No contraction: bit for bit that reference.
    ext_modules=[Extension(package_name + "._algorithm1", [package_name + "/_algorithm1.c"],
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
            "controller_node = constrained_smc_ros.controller_node:main",
            "sim_node = sim_node.two_link_sim_node:main",
            "mujoco_sim = sim_node.mujoco_sim_node:main",
            "manager_node = constrained_smc_ros.manager_node:main",
            "recorder_node = constrained_smc_ros.recorder_node:main",
            "description_publisher = constrained_smc_ros.description_publisher:main",
            "plot_run = constrained_smc_ros.plot_run:main",
            "offline_scenario = sim_node.offline:main",
            "offline_arm = sim_node.offline_arm:main",
        ],
    },
)
