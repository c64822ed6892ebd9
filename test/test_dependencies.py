"""The lock (requirements.txt) is made from the top-level list (requirements.in) and installed.

`make lock` regenerates the lock; these checks need no network: the lock satisfies every
requirement of the list, was made from this list (uv's ``# via -r requirements.in``
annotations name exactly the list), and the running venv has exactly the locked versions.
"""

from __future__ import annotations

import importlib.metadata as metadata
import re
import sys
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
REQUIREMENTS_IN = ROOT / 'requirements.in'
LOCK = ROOT / 'requirements.txt'
#: Installed in the venv but deliberately not in the lock: the venv's own installer.
NOT_LOCKED = {'pip'}
_PIN = re.compile(r'^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;#]+)\s*$')


def top_level() -> list[Requirement]:
    """Requirements of requirements.in (comments and blank lines dropped)."""
    lines = (line.split('#', 1)[0].strip() for line in REQUIREMENTS_IN.read_text().splitlines())
    return [Requirement(line) for line in lines if line]


def lock_pins() -> dict[str, Version]:
    """Canonical name -> pinned version of every requirement line of requirements.txt."""
    pins: dict[str, Version] = {}
    for line in LOCK.read_text().splitlines():
        if not line.strip() or line.lstrip().startswith('#'):
            continue
        match = _PIN.match(line)
        assert match, f'requirements.txt: not an exact pin: {line!r}'
        name = canonicalize_name(match[1])
        assert name not in pins, f'requirements.txt pins {name} twice'
        pins[name] = Version(match[2])
    return pins


def lock_direct_names() -> set[str]:
    """Names whose uv annotation says ``via -r requirements.in`` (the list the lock came from)."""
    direct: set[str] = set()
    current = None
    for line in LOCK.read_text().splitlines():
        match = _PIN.match(line)
        if match:
            current = canonicalize_name(match[1])
        elif current and re.fullmatch(r'\s*#\s+(via\s+)?-r requirements\.in', line):
            direct.add(current)
    return direct


def installed() -> dict[str, Version]:
    """Canonical name -> version of every distribution installed with a ``.dist-info``.

    The ros-* wheels also ship stale colcon ``*.egg-info`` dirs (rclpy 7.1.5, std_msgs, ...)
    that name no installed distribution; pip and uv install ``.dist-info`` only.
    """
    found: dict[str, Version] = {}
    for dist in metadata.distributions():
        path = getattr(dist, '_path', None)
        if path is None or Path(path).suffix != '.dist-info':
            continue
        found.setdefault(canonicalize_name(dist.metadata['Name']), Version(dist.version))
    return found


def test_lock_satisfies_every_top_level_requirement() -> None:
    pins = lock_pins()
    for req in top_level():
        if req.marker is not None and not req.marker.evaluate():
            continue
        name = canonicalize_name(req.name)
        assert name in pins, f'{req} (requirements.in) has no pin in requirements.txt'
        assert req.specifier.contains(pins[name], prereleases=True), (
            f'requirements.txt pins {name}=={pins[name]}, which does not satisfy {req}'
        )


def test_lock_was_made_from_this_list() -> None:
    """A line added to or removed from requirements.in without `make lock` shows up here."""
    listed = {canonicalize_name(req.name) for req in top_level()}
    assert lock_direct_names() == listed


def test_design_card_meta_packages_pin_the_jazzy_versions() -> None:
    """The card's ros-jazzy-* names are listed and require exactly the versions the graph runs."""
    listed = {canonicalize_name(req.name) for req in top_level()}
    pins = lock_pins()
    for meta, target, version in (
        ('ros-jazzy-rclpy', 'ros-rclpy', '7.1.6'),
        ('ros-jazzy-common-interfaces', 'ros-common-interfaces', '5.3.6'),
    ):
        assert meta in listed
        requires = [Requirement(r) for r in metadata.requires(meta) or []]
        exact = [r for r in requires if canonicalize_name(r.name) == target and r.marker is None]
        assert [str(r.specifier) for r in exact] == [f'=={version}'], requires
        assert pins[target] == Version(version)
    # The Jazzy (5.3.x) visualization_msgs, not a later distro's, comes with common_interfaces.
    assert pins['ros-visualization-msgs'] == Version('5.3.6')


@pytest.mark.skipif(sys.prefix == sys.base_prefix, reason='not running in a venv (make venv)')
def test_installed_venv_is_exactly_the_lock() -> None:
    pins = lock_pins()
    have = {
        name: version for name, version in installed().items()
        if name not in NOT_LOCKED and not name.startswith('twsbr-')
    }
    missing = {n: str(v) for n, v in pins.items() if n not in have}
    wrong = {n: (str(pins[n]), str(have[n])) for n in pins if n in have and have[n] != pins[n]}
    extra = {n: str(v) for n, v in have.items() if n not in pins}
    assert not missing, f'locked but not installed (run make venv): {missing}'
    assert not wrong, f'installed version differs from the lock (locked, installed): {wrong}'
    assert not extra, f'installed but not in the lock (add to requirements.in): {extra}'
