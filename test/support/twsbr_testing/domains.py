"""DDS domain IDs for tests: one no other live process on this machine holds, and never the one
the previous test of this process had.

Why the second rule: a node whose context was shut down but which is still referenced (rclpy
nodes are reference cycles: only the cyclic garbage collector frees them) keeps its DDS
participant, and its latched (transient local) writers still hand their last message to every
new reader of the domain. A clean-clone CI run lost sample 0 of the MuJoCo real-time test this
way: its plant got the previous test's ``recorder_ready`` at once and started the clock before
the test's own recorder was matched. (``test/graph/test_domains.py`` shows the rclpy
behaviour.)
"""

from __future__ import annotations

import fcntl
import itertools
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

#: DDS domain IDs handed out to tests. 1..100 keeps well clear of the default domain 0 and of
#: the UDP port range limit (Fast DDS allows up to 232); the benchmarks take 101..200.
DOMAIN_ID_MIN = 1
DOMAIN_ID_MAX = 100
#: Offset between consecutive reservations of a process (coprime with the 100 IDs, so a
#: process goes through every ID before it takes one again).
STRIDE = 7
LOCK_DIR = Path(tempfile.gettempdir()) / 'twsbr-ros-domain-locks'

_held: dict[int, int] = {}  # domain id -> fd of its lock file (held by this process)
_reservations = itertools.count()


def lock_free_domain_id(ids: Sequence[int], start: int) -> tuple[int, int]:
    """(domain id, fd of its held lock): the first of ``ids`` from index ``start`` on (cyclic)
    whose lock file under :data:`LOCK_DIR` this process can ``flock``; the lock lasts until
    the fd is closed or the process exits. The tests and the benchmarks share the directory.

    Raises:
        RuntimeError: every ID is held.
    """
    LOCK_DIR.mkdir(exist_ok=True)
    for i in range(len(ids)):
        domain_id = ids[(start + i) % len(ids)]
        if domain_id in _held:
            continue
        fd = os.open(LOCK_DIR / f'{domain_id}.lock', os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return domain_id, fd
    raise RuntimeError(f'all ROS domain IDs {ids[0]}..{ids[-1]} are in use')


def reserve_domain_id() -> int:
    """Reserve a test's DDS domain ID (:data:`DOMAIN_ID_MIN` .. :data:`DOMAIN_ID_MAX`).

    The n-th reservation of a process starts at ``pid + n * STRIDE`` (modulo the span), so
    concurrent pytest runs and tests never share a domain, and consecutive tests of one
    process never reuse one; held until :func:`release_domain_id` or the process exits.

    Raises:
        RuntimeError: every ID of the span is held.
    """
    ids = range(DOMAIN_ID_MIN, DOMAIN_ID_MAX + 1)
    domain_id, fd = lock_free_domain_id(ids, os.getpid() + next(_reservations) * STRIDE)
    _held[domain_id] = fd
    return domain_id


def release_domain_id(domain_id: int) -> None:
    """Give back a domain ID taken with :func:`reserve_domain_id`."""
    fd = _held.pop(domain_id, None)
    if fd is not None:
        os.close(fd)  # closing drops the flock
