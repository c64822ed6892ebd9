"""ament_python build script for twsbr_tools (colcon and pip)."""

from setuptools import setup
from setuptools.dist import Distribution

package_name = 'twsbr_tools'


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
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    # rosbags: rosbag2 reader/writer; plotly, pillow: the report's plots and animation;
    # websocket-client: twsbr_tools.browser (all pinned in the repository's requirements.txt).
    install_requires=['twsbr_core', 'twsbr_common', 'twsbr_offline', 'rosbags', 'numpy',
                      'pyyaml', 'plotly', 'pillow', 'websocket-client'],
    zip_safe=True,
    maintainer='twsbr maintainers',
    maintainer_email='twsbr@example.com',
    description='Record (rosbag2, MCAP or sqlite3), echo and report tools for the twsbr graph',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'twsbr-record = twsbr_tools.record:main',
            'twsbr-echo = twsbr_tools.echo:main',
            'twsbr-report = twsbr_tools.report:main',
        ],
    },
)
