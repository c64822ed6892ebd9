"""``twsbr-discovery-server``: the Fast DDS Discovery Server of the ros-fastrtps wheel.

::

    twsbr-discovery-server                      # id 0, UDP 11811, every interface
    twsbr-discovery-server --address 10.217.0.1 --port 11811

The Jazzy wheels ship the server (``fast-discovery-server``, also behind ``fastdds
discovery``) but not the library path it needs: the wheel's ``libfastrtps`` / ``libfastcdr``
and their vendored dependencies live in the venv's ``lib`` and ``site-packages/*.libs``
directories, which the binary's loader does not search. This command finds the binary and
those directories from the installed distributions' file lists and ``exec``s the server with
``LD_LIBRARY_PATH`` set, so it replaces this process (same pid, signals go to the server).

Clients then set ``ROS_DISCOVERY_SERVER=<address>:<port>`` (README, "Deploying on a robot").
Exit status 2 with one line on stderr when the binary cannot be found.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

PROG = 'twsbr-discovery-server'
BINARY = 'fast-discovery-server'
#: Distributions whose shared libraries the server links against.
DISTRIBUTIONS = ('ros-fastrtps', 'ros-fastcdr')
DEFAULT_PORT = 11811
EXIT_USAGE = 2


def _files(distribution: str) -> list[Path]:
    try:
        dist = importlib.metadata.distribution(distribution)
    except importlib.metadata.PackageNotFoundError:
        return []
    return [Path(dist.locate_file(f)).resolve() for f in dist.files or ()]


def find_binary() -> Path | None:
    """The wheel's ``fast-discovery-server`` (else one on ``PATH``)."""
    for path in _files('ros-fastrtps'):
        if path.name == BINARY and path.is_file():
            return path
    found = shutil.which(BINARY)
    return Path(found) if found else None


def library_dirs() -> list[str]:
    """Directories of the shared libraries of :data:`DISTRIBUTIONS`, in a stable order."""
    dirs: dict[str, None] = {}
    for dist in DISTRIBUTIONS:
        for path in _files(dist):
            if '.so' in path.suffixes or path.suffix == '.so':
                dirs[str(path.parent)] = None
    return list(dirs)


def server_command(server_id: int, address: str, port: int) -> tuple[list[str], dict[str, str]]:
    """(argv, environment) that run the server; raises FileNotFoundError without a binary."""
    binary = find_binary()
    if binary is None:
        raise FileNotFoundError(f'{BINARY} not found (is the ros-fastrtps wheel installed?)')
    env = dict(os.environ)
    env['LD_LIBRARY_PATH'] = os.pathsep.join(
        [*library_dirs(), *filter(None, [env.get('LD_LIBRARY_PATH')])]
    )
    argv = [str(binary), '-i', str(server_id), '-l', address, '-p', str(port)]
    return argv, env


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description='Run the Fast DDS Discovery Server of the ros-fastrtps wheel.')
    parser.add_argument('--server-id', type=int, default=0,
                        help='position of this server in ROS_DISCOVERY_SERVER (default: 0)')
    parser.add_argument('--address', default='0.0.0.0',
                        help='IPv4 address to listen on (default: every interface)')
    parser.add_argument('--port', type=int, default=DEFAULT_PORT,
                        help='UDP port (default: %(default)s)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not 0 <= args.server_id <= 255 or not 0 < args.port < 65536:
        print(f'{PROG}: error: --server-id must be 0..255 and --port 1..65535', file=sys.stderr)
        return EXIT_USAGE
    try:
        command, env = server_command(args.server_id, args.address, args.port)
    except FileNotFoundError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    sys.stdout.flush()
    os.execve(command[0], command, env)
    return 0  # not reached


if __name__ == '__main__':
    raise SystemExit(main())
