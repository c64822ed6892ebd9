"""ament_python build script for twsbr_offline (colcon and pip)."""

from setuptools import setup
from setuptools.dist import Distribution

package_name = "twsbr_offline"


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
    # tqdm is optional (progress bars on a terminal).
    install_requires=["twsbr_core", "numpy", "matplotlib"],
    python_requires=">=3.10",
    zip_safe=True,
    maintainer="twsbr maintainers",
    maintainer_email="twsbr@example.com",
    description=(
        "Offline applications of twsbr: simulation runs, batch and Monte Carlo engine, "
        "metrics, figures, the paper check and README tables"
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "twsbr-simulate = twsbr_offline.cli:main",
            "twsbr-paper-check = twsbr_offline.paper_check:main",
            "twsbr-montecarlo = twsbr_offline.montecarlo:main",
            "twsbr-montecarlo-table = twsbr_offline.montecarlo_table:main",
            "twsbr-envelope = twsbr_offline.envelope:main",
        ],
    },
)
