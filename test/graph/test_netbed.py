"""The network bed's helpers: /proc/net parsing and the address rule of the socket audit."""

from __future__ import annotations

import os
import secrets
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from twsbr_common.cdr import cdr_stamp_ns
from twsbr_testing import netbed
from twsbr_testing.network_run import (
    SUPPORT_DIR,
    TopicCount,
    parse_record_summary,
    trimmed_mean,
)

UDP = """\
  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode
  1: 0100007F:1C8C 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 111 2
  2: 0100D90A:1CE8 0200D90A:1CE9 01 00000000:00000000 00:00000000 00000000     0        0 222 2
  3: 0F02000A:0035 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 333 2
"""
UDP6 = (
    '  sl  local_address                         remote_address                        st\n'
    '  0: 00000000000000000000000001000000:1C8C 00000000000000000000000000000000:0000 07 '
    '00000000:00000000 00:00000000 00000000     0        0 444 2\n'
)


def test_proc_net_tables_parse_to_addresses_and_ports() -> None:
    table = netbed.parse_proc_net(UDP, 'udp')
    assert table[111].local == ('127.0.0.1', 7308)
    assert table[222].local == ('10.217.0.1', 7400) and table[222].remote == ('10.217.0.2', 7401)
    assert table[333].local == ('10.0.2.15', 53)
    assert netbed.parse_proc_net(UDP6, 'udp6')[444].local == ('::1', 7308)


def test_only_loopback_the_veth_subnet_and_multicast_are_allowed() -> None:
    for ok in ('0.0.0.0', '127.0.0.1', '10.217.0.2', '239.255.0.1', '::', '::1'):
        assert netbed.allowed_address(ok), ok
    for bad in ('10.0.2.15', '192.168.1.4', '10.217.1.1', 'fe80::1', '2001:db8::1'):
        assert not netbed.allowed_address(bad), bad


def test_audit_of_this_process_sees_its_own_sockets() -> None:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        seen, bad = netbed.audit_sockets([os.getpid()])
    assert seen >= 1 and bad == []


def test_recorder_summary_rows_parse() -> None:
    """The bed reads the recorder's own exit summary (format_summary), not a copy of it."""
    from twsbr_tools.record import TopicStats, format_summary

    diagnostics = TopicStats('diagnostic_msgs/msg/DiagnosticArray', received=2, written=2)
    positions = TopicStats('sensor_msgs/msg/JointState', received=3, written=3)
    positions.stamp_lost = 400
    text = format_summary(Path('b'), 'mcap', {'/diagnostics': diagnostics,
                                             '/measured_positions': positions}, 1.0)
    rows = parse_record_summary(text)
    assert set(rows) == {'/diagnostics', '/measured_positions'}
    assert rows['/measured_positions'] == TopicCount(3, 3, 400)
    assert rows['/diagnostics'] == TopicCount(2, 2, 0)


def test_cdr_header_stamp() -> None:
    data = bytes([0, 1, 0, 0]) + (7).to_bytes(4, 'little') + (5).to_bytes(4, 'little') + b'x'
    assert cdr_stamp_ns(data) == 7_000_000_005


def test_trimmed_mean_drops_the_extremes_only() -> None:
    assert trimmed_mean([1.0, 2.0, 3.0, 100.0, 0.0], trim=0.2) == 2.0
    assert trimmed_mean([1.0, 1.2, 0.8, 1.1, 0.9, 5.0, 0.1]) == 1.0  # 15 % of 7: one each end
    assert trimmed_mean([1.05]) == 1.05


UNAVAILABLE = netbed.unavailable_reason()
needs_netns = pytest.mark.skipif(UNAVAILABLE is not None,
                                 reason=f'no network namespaces: {UNAVAILABLE}')
#: Makes a bed, starts a process in its robot namespace, then is killed (no __exit__).
KILLED_OWNER = """
import os, signal, subprocess, time
from twsbr_testing import netbed
bed = netbed.TwoHostBed(lifetime_s=300.0).__enter__()
p = bed.popen(bed.robot, ['sleep', '300'], stdout=subprocess.DEVNULL,
              stderr=subprocess.DEVNULL)
print(bed.robot.netns, bed.laptop.netns, p.pid, flush=True)
time.sleep(0.2)
os.kill(os.getpid(), signal.SIGKILL)
"""


def _namespaces() -> set[str]:
    out = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True,
                         check=True).stdout
    return {line.split()[0] for line in out.splitlines() if line.strip()}


@needs_netns
def test_a_killed_owner_leaves_no_namespace_and_no_process() -> None:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        filter(None, (str(SUPPORT_DIR), os.environ.get('PYTHONPATH')))))
    done = subprocess.run([sys.executable, '-c', KILLED_OWNER], capture_output=True, text=True,
                          env=env, timeout=60)
    assert done.returncode == -signal.SIGKILL, done.stderr
    robot, laptop, pid = done.stdout.split()
    assert netbed.wait_for(lambda: not {robot, laptop} & _namespaces(), timeout=10.0)
    assert netbed.wait_for(lambda: not Path(f'/proc/{pid}').exists(), timeout=5.0)


@needs_netns
def test_expired_namespaces_are_removed_and_live_ones_kept() -> None:
    tag = secrets.token_hex(3)
    expired = f'twsbr-robot-{tag}-1'
    live = f'twsbr-laptop-{tag}-{int(time.time()) + 120}'
    for name in (expired, live):
        subprocess.run(['ip', 'netns', 'add', name], check=True, capture_output=True)
    try:
        removed = netbed.remove_expired()
        assert expired in removed and live not in removed
        names = _namespaces()
        assert expired not in names and live in names
    finally:
        for name in (expired, live):
            subprocess.run(['ip', 'netns', 'del', name], capture_output=True)
