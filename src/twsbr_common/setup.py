"""ament_python build script for twsbr_common (colcon and pip)."""

from setuptools import setup
from setuptools.dist import Distribution

package_name = 'twsbr_common'


class _Distribution(Distribution):
    """Make `pip install -e` install data_files (ament index marker, package.xml).

    setuptools' PEP 660 editable_wheel only installs data files if the distribution has
    a `has_data()` method, which it lacks, so editable installs silently drop data_files.
    Non-editable pip installs and colcon builds are unaffected.
    """

    def has_data(self) -> bool:
        return self.has_data_files()


setup(
    distclass=_Distribution,
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    package_data={package_name: ['fastdds_profiles.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['twsbr_core'],
    zip_safe=True,
    maintainer='twsbr maintainers',
    maintainer_email='twsbr@example.com',
    description=(
        'Shared rclpy plumbing of the twsbr nodes: parameters, QoS, executors, health, topics, '
        'the run\'s time series'
    ),
    license='Apache-2.0',
    python_requires='>=3.10',
)
