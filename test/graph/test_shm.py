"""twsbr_testing.shm: the shared-memory files of a SIGKILLed participant are removed between
tests, those of a live one are kept."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from twsbr_testing.shm import clean_dead_shared_memory

pytestmark = pytest.mark.ros
SHM = Path('/dev/shm')
PARTICIPANT = ("import rclpy, time\n"
               "rclpy.init()\n"
               "node = rclpy.create_node('shm_probe')\n"
               "print('ready', flush=True)\n"
               "time.sleep(120)\n")


def _files() -> set[str]:
    return {p.name for p in SHM.iterdir() if 'fastrtps' in p.name}


def _start(env: dict[str, str]) -> tuple[subprocess.Popen[str], set[str]]:
    """A participant process and the shared-memory files it created."""
    before = _files()
    proc = subprocess.Popen([sys.executable, '-c', PARTICIPANT], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    assert proc.stdout is not None and proc.stdout.readline() == 'ready\n'
    deadline = time.monotonic() + 10.0
    while not any(n.endswith('_el') for n in _files() - before):
        assert time.monotonic() < deadline, 'the participant created no locked shm file'
        time.sleep(0.05)
    return proc, _files() - before


def test_the_files_of_a_killed_participant_go_and_a_live_ones_stay(
        ros_env: dict[str, str]) -> None:
    live, live_files = _start(ros_env)
    dead, dead_files = _start(ros_env)
    try:
        dead.send_signal(signal.SIGKILL)
        dead.wait(10)
        assert dead_files <= _files()  # SIGKILL left them
        summary = clean_dead_shared_memory()
        assert 'zombie' in summary, summary
        left = _files()
        locks = {n for n in dead_files if n.endswith(('_el', '_sl'))}
        assert locks and not (locks | {n[:-3] for n in locks}) & left, (summary, left)
        assert live_files <= left  # locked by a live process: kept
    finally:
        for p in (live, dead):
            if p.poll() is None:
                p.kill()
            p.wait(10)
            assert p.stdout is not None
            p.stdout.close()
