"""ament_python build script for twsbr_mpc (colcon and pip)."""

from setuptools import setup
from setuptools.dist import Distribution

package_name = "twsbr_mpc"


class _Distribution(Distribution):
    """Let `pip install -e` install data_files too (setuptools' editable wheel drops them)."""

    def has_data(self) -> bool:
        return self.has_data_files()


setup(
    distclass=_Distribution,
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["twsbr_core", "numpy", "scipy", "proxsuite"],
    python_requires=">=3.10",
    zip_safe=True,
    maintainer="twsbr maintainers",
    maintainer_email="twsbr@example.com",
    description=(
        "Constrained linear MPC baseline of twsbr (ProxQP, wheel torque limits as constraints)"
    ),
    license="Apache-2.0",
    # twsbr_core.laws finds the control laws other packages provide by this group, so the
    # core builds the MPC for control.law = mpc without depending on this package.
    entry_points={
        "twsbr_core.control_laws": ["mpc = twsbr_mpc.controller:build"],
    },
)
