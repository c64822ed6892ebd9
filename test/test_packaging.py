"""Every package.xml declares exactly what its package imports, under rosdep's keys, with no cycle.

The imports of each ament package (``src/<pkg>/<pkg>/**.py``, every ``import`` statement,
including the lazy ones inside functions) are mapped to the dependency key they need: a ROS
package (a ``*_msgs`` package, ``rclpy``, ``ament_index_python``, a twsbr package) is its own
key; a Python library is its rosdep key as rosdep spells it (ros/rosdistro
``rosdep/python.yaml``); a library that rosdep does not know is a pip dependency, which must be
in the package's ``setup.py`` ``install_requires`` instead (and not in package.xml, where no
key would resolve). The test compares that set with the package.xml ``exec_depend``s in both
directions, validates each package.xml as format 3 with catkin_pkg, and checks that the twsbr
packages' dependency graph has no cycle.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from collections.abc import Iterator

import pytest
from catkin_pkg.package import parse_package

from twsbr_testing.paths import ROOT

SRC = ROOT / 'src'
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / 'package.xml').is_file())

#: Python module -> rosdep key (ros/rosdistro rosdep/python.yaml, checked 2026-12-15); None: rosdep
#: has no key, so it is a pip dependency of setup.py (name given).
PYTHON_KEYS: dict[str, str | None] = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'numba': 'python3-numba',
    'tqdm': 'python3-tqdm',
    'PIL': 'python3-pil',
    'mpl_toolkits': 'python3-matplotlib',
    'websockets': 'python3-websockets',
    'websocket': 'python3-websocket',  # websocket-client
    'mujoco': 'python3-mujoco-pip',
    'rosbags': 'python3-rosbags-pip',
    'mcap': None,
    'mcap_ros2': None,
    'plotly': None,
    'foxglove': None,
    'qpmpc': None,
    'proxsuite': None,
    'osqp': None,
}
#: pip distribution names of the modules rosdep does not know (setup.py install_requires).
PIP_NAMES = {
    'mcap': 'mcap', 'mcap_ros2': 'mcap-ros2-support', 'plotly': 'plotly',
    'foxglove': 'foxglove-sdk', 'qpmpc': 'qpmpc', 'proxsuite': 'proxsuite', 'osqp': 'osqp',
}
#: ROS packages (their import name is the package name).
ROS_PACKAGES = {
    'rclpy', 'ament_index_python', 'builtin_interfaces', 'rcl_interfaces', 'rosgraph_msgs',
    'std_msgs', 'std_srvs', 'sensor_msgs', 'trajectory_msgs', 'diagnostic_msgs',
    'geometry_msgs', 'visualization_msgs', 'nav_msgs', 'rosidl_runtime_py',
}


#: A message type named in code (``'sensor_msgs/msg/JointState'``) and loaded at run time.
TYPE_NAME = re.compile(r"""['"]([a-z][a-z0-9_]*)/(?:msg|srv|action)/[A-Z]\w*['"]""")


#: A twsbr module named in code to be started as a process (``'twsbr_sim.sim_node'``).
MODULE_NAME = re.compile(r"""['"](twsbr_[a-z0-9_]+(?:\.[a-z0-9_]+)+)['"]""")


def imported_modules(package: str) -> set[str]:
    """Top-level names of every module ``src/<package>/<package>`` imports (stdlib excluded).

    Imports are every ``import`` statement, plus what the code names as strings and uses at
    run time: the ROS interface packages of message types (the tools load those by name) and
    the twsbr modules it starts as processes (``python -m twsbr_sim.sim_node``).
    """
    names: set[str] = set()
    for path in (SRC / package / package).rglob('*.py'):
        text = path.read_text(encoding='utf-8')
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Import):
                names.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split('.')[0])
        names.update(m for m in TYPE_NAME.findall(text) if m in ROS_PACKAGES)
        names.update(m.split('.')[0] for m in MODULE_NAME.findall(text))
    return {n for n in names if n not in sys.stdlib_module_names and n != package}


def required_keys(package: str) -> tuple[set[str], set[str]]:
    """(package.xml keys, pip-only distributions) that ``package``'s imports need."""
    keys: set[str] = set()
    pip: set[str] = set()
    for module in imported_modules(package):
        if module.startswith('twsbr_') or module in ROS_PACKAGES:
            keys.add(module)
        elif module in PYTHON_KEYS:
            key = PYTHON_KEYS[module]
            if key is None:
                pip.add(PIP_NAMES[module])
            else:
                keys.add(key)
        else:
            raise AssertionError(
                f'{package} imports {module!r}: add its rosdep key (or None for pip) to '
                'PYTHON_KEYS, or the ROS package to ROS_PACKAGES'
            )
    return keys, pip


def declared_keys(package: str) -> set[str]:
    manifest = parse_package(str(SRC / package / 'package.xml'))
    deps = manifest.exec_depends + manifest.run_depends + manifest.build_export_depends
    deps += [d for d in manifest.build_depends if d.name != 'ament_python']
    return {d.name for d in deps}


def install_requires(package: str) -> set[str]:
    """The ``install_requires`` list of ``src/<package>/setup.py`` (a literal list)."""
    tree = ast.parse((SRC / package / 'setup.py').read_text(encoding='utf-8'))
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'install_requires':
            return {ast.literal_eval(e).split('[')[0] for e in node.value.elts}
    return set()


@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_is_valid_format_3(package: str) -> None:
    manifest = parse_package(str(SRC / package / 'package.xml'))
    manifest.validate()
    assert manifest.package_format == 3
    assert manifest.name == package
    assert (SRC / package / 'resource' / package).is_file()  # the ament index marker


@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_declares_exactly_what_the_package_imports(package: str) -> None:
    needed, _ = required_keys(package)
    declared = declared_keys(package)
    assert not needed - declared, f'{package}/package.xml misses {sorted(needed - declared)}'
    assert not declared - needed, f'{package}/package.xml lists unused {sorted(declared - needed)}'


@pytest.mark.parametrize('package', PACKAGES)
def test_pip_only_dependencies_are_in_setup_py(package: str) -> None:
    _, pip = required_keys(package)
    missing = pip - install_requires(package)
    assert not missing, f'{package}/setup.py install_requires misses {sorted(missing)}'


def _edges() -> dict[str, set[str]]:
    return {p: {d for d in declared_keys(p) if d.startswith('twsbr_')} for p in PACKAGES}


def test_no_dependency_cycle() -> None:
    edges = _edges()

    def visit(node: str, path: tuple[str, ...]) -> Iterator[tuple[str, ...]]:
        for dep in sorted(edges.get(node, ())):
            if dep in path:
                yield (*path[path.index(dep):], dep)
            else:
                yield from visit(dep, (*path, dep))

    cycles = [c for p in PACKAGES for c in visit(p, (p,))]
    assert not cycles, f'dependency cycle(s): {cycles[:3]}'


def test_algorithms_depend_on_numpy_scipy_yaml_only() -> None:
    """twsbr_core is the ROS-free algorithms package (numba optional): issue 12's rule."""
    assert declared_keys('twsbr_core') == {
        'python3-numpy', 'python3-scipy', 'python3-yaml', 'python3-numba',
    }


NODE_MODULES = (
    'twsbr_sim.sim_node', 'twsbr_observer.observer_node', 'twsbr_reference.reference_node',
    'twsbr_controller.controller_node', 'twsbr_controller.node', 'twsbr_ros2_control.adapter_node',
)


@pytest.mark.parametrize('module', NODE_MODULES)
def test_a_node_imports_no_offline_application_code(module: str) -> None:
    """A node install must not pull in matplotlib or the offline applications."""
    code = (
        f'import sys, {module}\n'
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('matplotlib', 'twsbr_offline', 'tqdm', 'control'))\n"
        'print(heavy)\n'
    )
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120, check=True).stdout
    assert out.strip() == '[]', f'{module} imports {out.strip()}'
