"""twsbr-discovery-server finds the wheel's server binary and the libraries it needs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from twsbr_bringup import discovery_server


def test_binary_and_libraries_come_from_the_wheels() -> None:
    binary = discovery_server.find_binary()
    assert binary is not None and os.access(binary, os.X_OK)
    dirs = discovery_server.library_dirs()
    found = {p.name for d in dirs for p in Path(d).iterdir()}
    assert any(n.startswith('libfastrtps.so') for n in found)
    assert any(n.startswith('libfastcdr.so') for n in found)


def test_the_server_starts_and_stops_on_sigint() -> None:
    argv, env = discovery_server.server_command(0, '127.0.0.1', 11899)
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert 'Server is running' in proc.stdout.readline() + proc.stdout.readline()
    finally:
        proc.send_signal(2)
        out = proc.communicate(timeout=10)[0]
    assert 'Server shut down' in out


def test_bad_arguments_are_one_line_and_exit_2() -> None:
    proc = subprocess.run(
        [sys.executable, '-m', 'twsbr_bringup.discovery_server', '--port', '0'],
        capture_output=True, text=True, timeout=30,
    )
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
