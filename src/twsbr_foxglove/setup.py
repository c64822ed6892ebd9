"""ament_python build script for twsbr_foxglove (colcon and pip)."""

from setuptools import setup
from setuptools.dist import Distribution

package_name = 'twsbr_foxglove'


class _Distribution(Distribution):
    """Make `pip install -e` install data_files (ament index marker, package.xml, layout).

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
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'layout.json']),
    ],
    # foxglove-sdk: the WebSocket server and schemas (pinned in the repository's requirements).
    install_requires=['twsbr_core', 'twsbr_bringup', 'foxglove-sdk'],
    zip_safe=True,
    maintainer='twsbr maintainers',
    maintainer_email='twsbr@example.com',
    description='Live view of the twsbr graph: Foxglove WebSocket bridge and RViz markers',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'twsbr-foxglove = twsbr_foxglove.bridge:main',
            'foxglove_bridge = twsbr_foxglove.bridge:main',
        ],
    },
)
