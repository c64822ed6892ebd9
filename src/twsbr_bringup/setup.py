"""ament_python build script for twsbr_bringup (colcon and pip)."""

from glob import glob

from setuptools import setup
from setuptools.dist import Distribution

package_name = 'twsbr_bringup'


class _Distribution(Distribution):
    """Make `pip install -e` install data_files (ament index marker, package.xml, config).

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
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))),
    ],
    install_requires=[
        'twsbr_core', 'twsbr_common', 'twsbr_offline',
        'twsbr_sim', 'twsbr_observer', 'twsbr_reference', 'twsbr_controller',
    ],
    zip_safe=True,
    maintainer='twsbr maintainers',
    maintainer_email='twsbr@example.com',
    description='Launcher (twsbr-launch), reset CLI (twsbr-reset) and Discovery Server '
                '(twsbr-discovery-server) of the twsbr graph',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'twsbr-launch = twsbr_bringup.launch:main',
            'twsbr-container = twsbr_bringup.container:main',
            'twsbr-reset = twsbr_bringup.reset:main',
            'twsbr-discovery-server = twsbr_bringup.discovery_server:main',
        ],
    },
)
