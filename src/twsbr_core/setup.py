"""Build script for twsbr_core: pip (venv) and colcon (ament_python) alike.

twsbr_core has no rclpy dependency; it is an ament_python package only so that colcon
builds it beside the node packages that depend on it.
"""

from setuptools import find_packages, setup
from setuptools.dist import Distribution

package_name = "twsbr_core"


class _Distribution(Distribution):
    """Let `pip install -e` install data_files too (setuptools' editable wheel drops them)."""

    def has_data(self) -> bool:
        return self.has_data_files()


setup(
    distclass=_Distribution,
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=[package_name, package_name + ".*"]),
    package_data={package_name: ["scenarios/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["numpy", "scipy", "pyyaml"],
    # numba compiles twsbr_core.kernels (about 40x faster); without it they run as Python.
    extras_require={"fast": ["numba"]},
    python_requires=">=3.10",
    zip_safe=False,
    maintainer="twsbr maintainers",
    maintainer_email="twsbr@example.com",
    description=(
        "ROS-free algorithms of twsbr: plant models, adaptive observer, sliding-mode and LQR "
        "laws, references, plant, scenarios, the closed loop"
    ),
    license="Apache-2.0",
)
