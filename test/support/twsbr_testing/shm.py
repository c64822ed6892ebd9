"""Fast DDS's shared-memory files left by dead processes: found and removed between tests.

A process that dies without closing its participant (SIGKILL, a crash) leaves its
shared-memory ports and segments in ``/dev/shm``. Fast DDS reopens an existing port when a
later participant uses the same port id (the same domain and participant index: another
test's, or a restart's) and first checks that port's listeners, in the opening thread, for up
to the dead creator's ``healthy_check_timeout_ms`` (1 s) in steps of a third of it
(``SharedMemGlobal::open_port``). So one test's SIGKILL could stall a node of a later test by
a third of a second: a clean-clone CI run on this machine, with ``/dev/shm`` holding some
thousand such files of earlier runs, had the simulator silent 0.339 s in a test that killed
nothing, and the controller latch ``stale_estimate``. ``fastdds shm clean``, the tool the ROS
wheels install with Fast DDS, removes the files whose lock no live process holds.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path


def clean_dead_shared_memory() -> str:
    """Run ``fastdds shm clean`` (this interpreter's ``bin/``, else ``PATH``); its summary.

    Files of live participants are kept: each holds a lock on them. A participant being created
    at that very moment holds its lock only just after creating the port, so this is run while
    no test's processes start (between tests), never beside another test run.

    Raises:
        FileNotFoundError: the ``fastdds`` tool is not installed.
    """
    tool = shutil.which('fastdds', path=str(Path(sys.executable).parent)) or shutil.which(
        'fastdds')
    if tool is None:
        raise FileNotFoundError('fastdds (installed with the ROS wheels) not found')
    out = subprocess.run([tool, 'shm', 'clean'], capture_output=True, text=True, timeout=60,
                         check=True)
    return ' '.join(out.stdout.split())
